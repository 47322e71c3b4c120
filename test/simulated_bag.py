"""
Write an offline simulation as the bag a lockstep ROS run of it records, without ROS.

The same topics, types, stamps and layouts the nodes publish (``friction_drive_axis.interface``):
``joint_states`` and ``joint_command`` per tick, ``controller_state`` with the simulated internal
signals (P, I, D and feed-forward terms are not kept by the simulation and are ``nan``),
``setpoint`` ahead of each step, ``/clock``, one ``step_events`` message per step with the
metrics the sequencer computes (:func:`~friction_drive_axis.core.steps.report.step_event_values`)
and its numeric twin on ``step_results``,
the simulated backend's ``axis_driver/sim/true_state`` (unless ``true_state=False``) and the
configuration records. Receive times are the stamps plus a fixed latency.

For analysis tests, benchmarks and for trying ``analyze_bag`` / Foxglove without a ROS graph
(the messages are serialized by the package's CDR codec and rclpy's serializer; no node runs).
"""

from dataclasses import replace
from pathlib import Path
from typing import List, Optional, Sequence, Tuple

from friction_drive_axis import interface
from friction_drive_axis.bag.bag_folder import Recording
from friction_drive_axis.bag.message_definitions import MessageDefinitions
from friction_drive_axis.bag.metadata_yaml import QosProfile
from friction_drive_axis.bag.run_config import (CONFIG_RECORD, config_record,
                                                effective_params_tree, PARAMS_FILE_RECORD,
                                                params_file_record)
from friction_drive_axis.cdr import encode_clock, encode_joint_state
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import to_params_tree, with_overrides
from friction_drive_axis.core.config.recorder import RecorderConfig
from friction_drive_axis.core.simulation.closed_loop import simulate, SimulationResult
from friction_drive_axis.core.simulation.study import with_controller
from friction_drive_axis.core.steps.metrics import analyze_steps, StepWindow
from friction_drive_axis.core.steps.plans import StepPlan
from friction_drive_axis.core.steps.report import (step_event_values, STEP_RESULT_FIELDS,
                                                   step_result_values, StepReport)
from friction_drive_axis.core.steps.windows import lead_ns
from friction_drive_axis.interface import CONTROLLER_STATE_FIELDS as STATE_FIELDS
from friction_drive_axis.nodes.messages import diagnostic_array
from friction_drive_axis.nodes.qos import LOOP_QOS, SETPOINT_QOS
from friction_drive_axis.nodes.recorder.bag_recorder import offered_profile
from friction_drive_axis.timebase import ns_to_s
import numpy as np
from rclpy.serialization import serialize_message
import yaml
_STATE_SIGNALS = {'target_m': 'target_m', 'reference_m': 'reference_m', 'position_m': 'y_m',
                  'imc_a_pred_m_s2': 'imc_a_pred_m_s2', 'imc_a_meas_m_s2': 'imc_a_meas_m_s2',
                  'imc_error_filtered_m_s2': 'imc_error_filtered_m_s2',
                  'imc_estimate_n': 'imc_estimate_n', 'imc_compensation_n': 'imc_compensation_n',
                  'output_n': 'command_n', 'applied_n': 'applied_n',
                  'excitation_n': 'excitation_n', 'excitation_m': 'excitation_m'}


def step_reports(config: AxisConfig, plan: StepPlan, result: SimulationResult, controller: str,
                 plan_id: int = 1, first_step_id: int = 1) -> List[StepReport]:
    """Return the step reports the sequencer would publish for ``plan`` run as ``result``."""
    ends = [s.time_ns for s in plan.steps[1:]] + [plan.end_ns]
    windows = [StepWindow(ns_to_s(s.time_ns), s.size_m, s.target_m, ns_to_s(end))
               for s, end in zip(plan.steps, ends)]
    t_ns = np.arange(result.ticks, dtype=np.int64) * config.shared.period_ns
    metrics = analyze_steps(ns_to_s(t_ns), result.y_m, windows, config.sequencer.metrics,
                            config.shared.encoder.effective[0])
    reports = []
    for k, (step, m) in enumerate(zip(plan.steps, metrics)):
        end = plan.steps[k + 1].time_ns if k + 1 < len(plan.steps) else plan.end_ns
        samples = int(np.count_nonzero((t_ns >= step.time_ns) & (t_ns < end)))
        reports.append(StepReport(first_step_id + k, plan_id, 'run', step.size_m, step.target_m,
                                  step.time_ns, end, m, samples, 0, controller=controller))
    return reports


def write_simulated_bag(path: Path, config: AxisConfig, plan: StepPlan,
                        controller: str = 'pid+imc', namespace: str = interface.DEFAULT_NAMESPACE,
                        recorder: Optional[RecorderConfig] = None, latency_ns: int = 150_000,
                        events: bool = True, params_text: Optional[str] = None,
                        excitations: Sequence[Tuple[int, bool]] = (),
                        true_state: bool = True) -> SimulationResult:
    """
    Simulate ``plan`` and write it as a bag folder at ``path`` (which must not exist).

    :param config: the whole configuration (the bag's configuration records hold it, with the
        sequencer's ``dwell_s`` set to the plan's dwell, as a sequencer that ran it had).
    :param plan: absolute step times from t = 0.
    :param controller: ``'pid'`` or ``'pid+imc'``.
    :param namespace: namespace of the topics.
    :param recorder: file settings (default: one file, zstd).
    :param latency_ns: receive time minus stamp of every message.
    :param events: write ``step_events`` (else only the signals and set-points).
    :param params_text: the parameters-file text to store (default: the config, dumped).
    :param excitations: ``(time_ns, start)`` of the controller's excitation (``~/excite``).
    :param true_state: write the true state, as a sim driver with ``publish_true_state`` does.
    :returns: the simulation.
    """
    cfg = with_overrides(with_controller(config, controller),
                         {'sequencer.dwell_s': ns_to_s(plan.dwell_ns)})
    result = simulate(cfg, plan, excitations)
    definitions = MessageDefinitions()
    recording = Recording(Path(path), recorder or RecorderConfig(), definitions, 'jazzy')
    text = params_text or yaml.safe_dump(to_params_tree(cfg), sort_keys=False)
    recording.add_metadata(PARAMS_FILE_RECORD, params_file_record('simulated.yaml', text))
    tree, sources = effective_params_tree(text, [])
    recording.add_metadata(CONFIG_RECORD, config_record(tree, sources))
    ns = namespace.rstrip('/')
    # as a recorder sees the nodes' writers through discovery: history and depth unknown
    loop = replace(offered_profile(LOOP_QOS), history='unknown', depth=0)
    latched = replace(offered_profile(SETPOINT_QOS), history='unknown', depth=0)
    period = cfg.shared.period_ns

    def topic(name: str, qos: QosProfile = loop, ticked: bool = False):
        full = name if name.startswith('/') else f'{ns}/{name}'
        return recording.add_topic(full, interface.TOPIC_TYPES[name], [qos],
                                   period_ns=period if ticked else None)

    states = topic(interface.JOINT_STATES, ticked=True)
    commands = topic(interface.JOINT_COMMAND, ticked=True)
    record = topic(interface.CONTROLLER_STATE, ticked=True)
    setpoints = topic(interface.SETPOINT, latched)
    clock = topic(interface.CLOCK)
    step_events = topic(interface.STEP_EVENTS, latched) if events else None
    step_results = topic(interface.STEP_RESULTS, latched) if events else None
    truth = topic(interface.SIM_TRUE_STATE_IN_NAMESPACE, ticked=True) if true_state else None
    joint = [cfg.shared.joint_name]
    signals = result.signals
    state_cols = [signals[_STATE_SIGNALS[f]] if f in _STATE_SIGNALS else None
                  for f in STATE_FIELDS]
    nan_col = np.full(result.ticks, np.nan)
    rows = np.column_stack([c if c is not None else nan_col for c in state_cols])
    rows[:, STATE_FIELDS.index('error_m')] = signals['reference_m'] - signals['y_m']
    lead = lead_ns(cfg.sequencer, period)
    pending = sorted((s.time_ns - lead, s) for s in plan.steps)
    due = sorted(((r.window_end_ns + 6 * period, r.step_id), r)
                 for r in step_reports(cfg, plan, result, controller)) if events else []
    y, applied, command = signals['y_m'], signals['applied_n'], signals['command_n']
    x_true, v_true, friction = signals['x_true_m'], signals['v_true_m_s'], signals['friction_n']
    dt = cfg.shared.dt_s
    for k in range(result.ticks):
        t = k * period
        log = t + latency_ns
        while pending and pending[0][0] <= t:
            _, step = pending.pop(0)
            recording.write(setpoints, encode_joint_state(step.time_ns, joint, [step.target_m]),
                            log)
        velocity = (y[k] - y[k - 1]) / dt if k else 0.0
        recording.write(states, encode_joint_state(t, joint, [float(y[k])], [velocity],
                                                   [float(applied[k - 1]) if k else 0.0]), log)
        recording.write(clock, encode_clock(t), log)
        if truth is not None:
            recording.write(truth, encode_joint_state(t, joint, [float(x_true[k])],
                                                      [float(v_true[k])], [float(friction[k])]),
                            log)
        recording.write(commands, encode_joint_state(t, joint, effort=[float(command[k])]),
                        log + latency_ns)
        recording.write(record, encode_joint_state(t, STATE_FIELDS, rows[k].tolist()),
                        log + latency_ns)
        while due and due[0][0][0] <= t:
            report = due.pop(0)[1]
            recording.write(step_events, _event(report, ns), log)
            recording.write(step_results, _results(report), log)
    end_log = result.ticks * period + latency_ns
    for _, report in due:  # the last window closes after the last tick
        recording.write(step_events, _event(report, ns), end_log)
        recording.write(step_results, _results(report), end_log)
    recording.close()
    return result


def _results(report: StepReport) -> bytes:
    """Return the serialized step_results record of a report, as the sequencer publishes it."""
    return encode_joint_state(report.command_stamp_ns, STEP_RESULT_FIELDS,
                              step_result_values(report))


def _event(report: StepReport, ns: str) -> bytes:
    """Return the serialized step_events message of a report, as the sequencer publishes it."""
    return serialize_message(diagnostic_array(
        report.command_stamp_ns, 'step_sequencer: step', f'{ns}/{interface.SEQUENCER_NODE}',
        'ok', '', step_event_values(report)))
