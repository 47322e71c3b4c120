"""Configuration: the shipped file, the schema's type and range checks, cross-field rules."""

from pathlib import Path

from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import (check_controller, ControllerConfig,
                                                        ImcConfig, PidConfig)
from friction_drive_axis.core.config.driver import check_driver, DriverConfig
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         node_parameters, parse_params,
                                                         with_overrides)
from friction_drive_axis.core.config.plant import FrictionConfig, LoadConfig, PlantConfig
from friction_drive_axis.core.config.schema import from_flat, leaves, to_flat
from friction_drive_axis.core.config.sequencer import MetricsConfig, SequencerConfig
from friction_drive_axis.core.config.shared import EncoderConfig, SharedConfig
from friction_drive_axis.errors import ConfigurationError
import pytest
import yaml

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml'


def tree(**sections):
    return {key: {'ros__parameters': value} for key, value in sections.items()}


def test_shipped_file_loads_with_the_documented_defaults():
    cfg = load_params_file(CONFIG)
    assert cfg.shared.rate_hz == 2000.0
    assert cfg.shared.period_ns == 500_000
    assert cfg.driver.plant.contact_stiffness_n_per_m == 110e6
    assert cfg.controller.imc.cutoff_hz == 300.0
    assert cfg.shared.encoder.effective == (2.67e-9, 1e-9)
    # the file restates the schema's defaults (custom_steps_m is the only extra)
    assert cfg.replace(sequencer=AxisConfig().sequencer) == AxisConfig()


def test_dump_and_load_round_trip(tmp_path):
    cfg = with_overrides(AxisConfig(), {'shared.rate_hz': 5000.0, 'controller.imc.order': 1,
                                        'sequencer.custom_steps_m': (1e-8, -2e-8)})
    path = tmp_path / 'p.yaml'
    dump_params_file(cfg, path)
    assert load_params_file(path) == cfg


@pytest.mark.parametrize('key, body, field', [
    ('/**/axis_driver', {'plant': {'carriage_mass_kg': -1.0}}, 'driver.plant.carriage_mass_kg'),
    ('/**', {'dac_bits': 7}, 'shared.dac_bits'),
    ('/**/axis_controller', {'imc': {'cutoff_hz': 500.0}}, 'imc.cutoff_hz'),
    ('/**', {'rate_hz': 500.0}, 'rate_hz'),
    ('/**/axis_controller', {'pid': {'kp_gain': 1.0}}, 'controller.pid.kp_gain'),
    ('/**', {'rate_hz': 2000}, 'shared.rate_hz'),
    ('/**/axis_controller', {'pid': {'anti_windup': 'sometimes'}}, 'controller.pid.anti_windup'),
])
def test_invalid_values_name_the_field(key, body, field):
    with pytest.raises(ConfigurationError) as info:
        parse_params(tree(**{key: body}))
    err = info.value
    assert err.field == field
    assert field in str(err) and 'allowed' in str(err)


def test_integer_for_float_tells_how_to_write_it():
    with pytest.raises(ConfigurationError, match=r'write 2000\.0'):
        parse_params(tree(**{'/**': {'rate_hz': 2000}}))


def test_servo_period_must_beat_tau_sys():
    # tau_sys = 2 pi sqrt(10 / 110e6) = 1.894 ms: 500 Hz (2 ms) is too slow, 600 Hz is fine
    with pytest.raises(ConfigurationError, match='tau_sys'):
        check_driver(SharedConfig(rate_hz=500.0), DriverConfig())
    check_driver(SharedConfig(rate_hz=600.0), DriverConfig())


def test_imc_cutoff_below_a_quarter_of_the_rate():
    check_controller(SharedConfig(), ControllerConfig(imc=ImcConfig(cutoff_hz=499.9)))
    with pytest.raises(ConfigurationError, match='imc.cutoff_hz'):
        check_controller(SharedConfig(), ControllerConfig(imc=ImcConfig(cutoff_hz=500.0)))


def test_tracking_time_not_below_the_servo_period_with_back_calculation():
    # the integrator's tracking pole 1 - dt/Tt oscillates for Tt < dt and diverges below dt/2
    check_controller(SharedConfig(), ControllerConfig(pid=PidConfig(tracking_time_s=5e-4)))
    with pytest.raises(ConfigurationError, match='pid.tracking_time_s'):
        check_controller(SharedConfig(), ControllerConfig(pid=PidConfig(tracking_time_s=2e-4)))
    check_controller(SharedConfig(), ControllerConfig(
        pid=PidConfig(tracking_time_s=2e-4, anti_windup='clamping')))


def test_periodic_load_must_be_resolved_by_the_sub_step():
    # 250 us sub-steps sample the load; at 4 kHz it would alias to nothing
    PlantConfig(load=LoadConfig(amplitude_n=1.0, frequency_hz=400.0))
    with pytest.raises(ConfigurationError, match='load.frequency_hz'):
        PlantConfig(load=LoadConfig(amplitude_n=1.0, frequency_hz=4000.0))
    PlantConfig(load=LoadConfig(amplitude_n=1.0, frequency_hz=4000.0), substep_max_s=2e-5)
    PlantConfig(load=LoadConfig(amplitude_n=0.0, frequency_hz=4000.0))  # off: not checked


def test_start_inside_the_travel_limits():
    with pytest.raises(ConfigurationError, match='plant.initial_position_m'):
        check_driver(SharedConfig(), DriverConfig(plant=PlantConfig(initial_position_m=5.0)))
    check_driver(SharedConfig(), DriverConfig(plant=PlantConfig(initial_position_m=0.05)))


def test_metrics_baseline_inside_the_dwell():
    with pytest.raises(ConfigurationError, match='metrics.baseline_s'):
        SequencerConfig(dwell_s=0.5, metrics=MetricsConfig(baseline_s=0.5))
    SequencerConfig(dwell_s=0.5, metrics=MetricsConfig(baseline_s=0.1))


def test_unknown_node_and_bad_sections():
    with pytest.raises(ConfigurationError, match='node'):
        parse_params(tree(**{'/**/axis_bogus': {}}))
    with pytest.raises(ConfigurationError, match='ros__parameters'):
        parse_params({'/**': {'rate_hz': 2000.0}})
    with pytest.raises(ConfigurationError, match='unknown'):
        parse_params(tree(**{'/**': {'pid': {'kp_n_per_m': 1.0}}}))


def test_yaml_exponent_without_dot_is_a_float(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text(yaml.safe_dump(tree(**{'/**/step_sequencer': {}}))
                    + '/**/axis_driver:\n  ros__parameters:\n    plant:\n'
                    '      substep_max_s: 5e-5\n')
    assert load_params_file(path).driver.plant.substep_max_s == 5e-5


def test_encoder_presets_and_custom():
    assert EncoderConfig(preset='1nm').effective == (0.167e-9, 0.1e-9)
    custom = EncoderConfig(preset='custom', noise_std_m=1e-9, resolution_m=5e-10)
    assert custom.effective == (1e-9, 5e-10)
    with pytest.raises(ConfigurationError, match='noise_std_m'):
        EncoderConfig(preset='16nm', noise_std_m=1e-9)
    with pytest.raises(ConfigurationError, match='resolution_m'):
        EncoderConfig(preset='custom')


def test_non_finite_and_travel_limits():
    with pytest.raises(ConfigurationError, match='finite'):
        PlantConfig(contact_damping_n_s_per_m=float('nan'))
    with pytest.raises(ConfigurationError, match='position_max_m'):
        SharedConfig(position_min_m=0.1, position_max_m=0.1)


def test_schema_leaves_are_complete_and_flat_round_trip():
    names = [leaf.name for leaf in leaves(ControllerConfig)]
    assert 'pid.kp_n_per_m' in names and 'imc.cutoff_hz' in names
    assert len(names) == len(set(names))
    for leaf in leaves(AxisConfig):
        assert leaf.spec.description, leaf.name
        assert isinstance(leaf.default, leaf.value_type), leaf.name
    c = ControllerConfig()
    assert from_flat(ControllerConfig, to_flat(c)) == c


def test_node_parameters_are_shared_plus_own():
    params = node_parameters(AxisConfig(), 'axis_controller')
    assert params['rate_hz'] == 2000.0 and params['pid.kp_n_per_m'] == 2.36e5
    assert 'plant.seed' not in params


def test_substep_beyond_what_the_friction_coupling_integrates_is_refused():
    """The bound: the coupling's numerical damping (w h)^3 / 16 <= 20 % of the physical one."""
    plant = PlantConfig()
    assert plant.substep_bound_s == pytest.approx(273e-6, rel=0.01)
    assert plant.substep_max_s < plant.substep_bound_s  # the default passes
    w, zeta = plant.pre_rolling_rad_s, plant.pre_rolling_damping_ratio
    assert (w * plant.substep_bound_s) ** 3 / 16 == pytest.approx(0.2 * zeta)
    with pytest.raises(ConfigurationError, match=r'substep_max_s = 0.001 .*<= 0.000273 s'):
        PlantConfig(substep_max_s=1e-3)
    # without pre-rolling friction there is nothing to couple
    PlantConfig(substep_max_s=1e-3, friction=FrictionConfig(model='none'))
