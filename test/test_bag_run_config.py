"""The run's configuration in a bag: records, the effective parameters file, reading it back."""

from pathlib import Path

from friction_drive_axis.bag.run_config import (config_from_records, CONFIG_RECORD, config_record,
                                                effective_params_tree, NODE_PARAMETERS_RECORD,
                                                node_parameters_record, PARAMS_FILE_RECORD,
                                                params_file_record, read_node_parameters)
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import load_params_file, parse_params
from friction_drive_axis.errors import ConfigurationError
import pytest
import yaml

CONFIG = Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml'
TEXT = CONFIG.read_text()


def test_node_parameters_round_trip_exactly():
    params = {'pid.kp_n_per_m': 123456.789e-3, 'custom_steps_m': (1e-9, -2.5e-9),
              'topics': ['a', '/b'], 'steps': 3, 'use_sim_time': False}
    node, back = read_node_parameters(node_parameters_record('/axis/step_sequencer', params))
    assert node == '/axis/step_sequencer'
    assert back == {**params, 'custom_steps_m': [1e-9, -2.5e-9]}


def test_live_parameters_override_the_file_and_unknown_ones_are_dropped():
    nodes = [('/axis/axis_controller', {'rate_hz': 2000.0, 'pid.kp_n_per_m': 1.0e5,
                                        'use_sim_time': False, 'qos_overrides./x': 1}),
             ('/axis/step_sequencer', {'steps': 3, 'dwell_s': 0.25, 'rate_hz': 2000.0}),
             ('/axis/harness_client', {'anything': 1})]
    tree, sources = effective_params_tree(TEXT, nodes)
    config = parse_params(tree)  # what analyze_bag loads
    base = load_params_file(CONFIG)
    assert config.controller.pid.kp_n_per_m == 1.0e5
    assert (config.sequencer.steps, config.sequencer.dwell_s) == (3, 0.25)
    assert config.driver == base.driver and config.shared == base.shared
    assert sources == ['params file', 'parameters of axis_controller',
                       'parameters of step_sequencer']


def test_shared_parameters_come_from_the_driver_first():
    nodes = [('/axis/axis_controller', {'rate_hz': 2000.0}),
             ('/axis/axis_driver', {'rate_hz': 5000.0, 'plant.seed': 9})]
    config = parse_params(effective_params_tree(None, nodes)[0])
    assert config.shared.rate_hz == 5000.0 and config.driver.plant.seed == 9


def test_invalid_values_are_refused():
    with pytest.raises(ConfigurationError, match='rate_hz'):
        effective_params_tree(TEXT, [('/axis/axis_driver', {'rate_hz': 10.0})])


def test_config_from_records_prefers_the_last_config_record():
    tree, sources = effective_params_tree(TEXT, [('/axis/step_sequencer', {'steps': 2})])
    later, _ = effective_params_tree(TEXT, [('/axis/step_sequencer', {'steps': 5})])
    records = [(PARAMS_FILE_RECORD, params_file_record('axis_sim.yaml', TEXT)),
               (CONFIG_RECORD, config_record(tree, sources)),
               (CONFIG_RECORD, config_record(later, sources))]
    config, source = config_from_records(records)
    assert config.sequencer.steps == 5 and 'params file' in source
    # the stored text is a parameters file: rcl-style YAML with ros__parameters sections
    assert set(yaml.safe_load(records[-1][1]['params_yaml'])['/**']) == {'ros__parameters'}


def test_config_rebuilt_without_config_record_and_missing_or_bad():
    records = [(PARAMS_FILE_RECORD, params_file_record('x', TEXT)),
               (NODE_PARAMETERS_RECORD, node_parameters_record('/axis/axis_driver',
                                                               {'plant.seed': 4}))]
    config, source = config_from_records(records)
    assert config.driver.plant.seed == 4 and source == 'params file, parameters of axis_driver'
    assert config_from_records([]) == (None, 'the bag holds no configuration record')
    bad = [(PARAMS_FILE_RECORD, params_file_record('x', '/**:\n  ros__parameters:\n'
                                                   '    rate_hz: 1\n'))]
    config, source = config_from_records(bad)
    assert config.shared.rate_hz == 2000.0 and 'left out: shared.rate_hz' in source
    config, reason = config_from_records([(CONFIG_RECORD, {'params_yaml': '- a list'})])
    assert config is None and 'invalid' in reason
    assert config_from_records([(CONFIG_RECORD, {'params_yaml': '{}', 'sources': 's'})])[0] \
        == AxisConfig()


def test_parameters_this_version_refuses_are_left_out_and_named():
    tree, sources = effective_params_tree(TEXT, [])
    tree['/**/axis_driver']['ros__parameters']['plant.seed'] = 'seven'  # a type that changed
    tree['/**/axis_controller']['ros__parameters']['pid.removed_gain'] = 1.0  # a renamed key
    config, source = config_from_records([(CONFIG_RECORD, config_record(tree, sources))])
    assert config.driver.plant == load_params_file(CONFIG).driver.plant.replace(seed=1)
    assert 'left out: ' in source and 'driver.plant.seed' in source
    assert 'controller.pid.removed_gain' in source
