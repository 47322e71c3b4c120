"""The shipped Foxglove and PlotJuggler layouts plot what a recording of the axis holds."""

from pathlib import Path

from friction_drive_axis import interface
from friction_drive_axis.core.config.params_file import load_params_file
from friction_drive_axis.core.steps.plans import make_plan
from friction_drive_axis.core.steps.report import STEP_RESULT_FIELDS
from layout_refs import check_against_bag, foxglove_topics, layout_refs, NAMESPACE
from simulated_bag import write_simulated_bag

CONFIG = load_params_file(Path(__file__).resolve().parent.parent / 'config' / 'axis_sim.yaml')
#: the self-describing records: their names are the fields, in this order
NAMED = {f'{NAMESPACE}/{interface.CONTROLLER_STATE}': interface.CONTROLLER_STATE_FIELDS,
         f'{NAMESPACE}/{interface.STEP_RESULTS}': STEP_RESULT_FIELDS}


def _relative(topic: str) -> str:
    """Return a topic as interface names it (relative to the axis namespace, or absolute)."""
    prefix = f'{NAMESPACE}/'
    return topic[len(prefix):] if topic.startswith(prefix) else topic


def _recorded(topic: str) -> bool:
    return _relative(topic) in interface.RECORDED_TOPICS


def test_every_layout_series_is_a_recorded_field_under_its_name():
    refs = layout_refs()
    assert {r.source for r in refs} == {'foxglove', 'plotjuggler'}
    for r in refs:
        assert _recorded(r.topic), r
        assert interface.TOPIC_TYPES[_relative(r.topic)] == 'sensor_msgs/msg/JointState', r
        fields = NAMED.get(r.topic)
        if fields is not None:  # controller_state, step_results: position only, by name
            assert r.field == 'position' and r.name in fields, r
            if r.index is not None:
                assert fields[r.index] == r.name, r
        elif r.source == 'plotjuggler':  # joint_states, the true state: the joint's name
            assert r.name == CONFIG.shared.joint_name, r
        else:
            assert r.index == 0, r
    for topic in foxglove_topics():
        assert _recorded(topic), topic
    # what a user opens the layout for: the loop, the IMC and the step results, in both tools
    for source in ('foxglove', 'plotjuggler'):
        names = {r.name for r in refs if r.source == source}
        assert {'target_m', 'error_m', 'output_n', 'imc_compensation_n', 'imc_a_meas_m_s2',
                't90_s', 'delay_s', 'steady_state_error_rms_m'} <= names, (source, names)


def test_the_layouts_match_a_simulated_recording(tmp_path):
    plan = make_plan((25e-9, -25e-9), 0.3, start_s=0.1)
    write_simulated_bag(tmp_path / 'bag', CONFIG, plan, 'pid+imc')
    # the simulated bag writes the loop, the step topics and the true state, not the nodes'
    # status (the demo's bag has it: test_campaign checks the layouts against it too)
    counts = check_against_bag(tmp_path / 'bag', optional=(interface.DIAGNOSTICS,))
    assert counts[f'{NAMESPACE}/{interface.STEP_RESULTS}'] == 2
    assert counts[f'{NAMESPACE}/{interface.CONTROLLER_STATE}'] > 1000
