"""
The package's ROS interface as plain data: topic and service names, types and message layouts.

ROS-free on purpose: the nodes build their publishers from it and the bag analysis decodes
recordings with it, so the two cannot drift apart. Standard message types only (an ament_python
package cannot generate interfaces); every number on a topic is SI (REP 103). Names are relative,
so a namespace (``/axis`` by default) puts several axes side by side.

A leaf of the package: it imports nothing from it, and every layer may import it.
"""

from typing import NamedTuple
# -- node names ----------------------------------------------------------------------------------
DRIVER_NODE = 'axis_driver'
CONTROLLER_NODE = 'axis_controller'
SEQUENCER_NODE = 'step_sequencer'
RECORDER_NODE = 'mcap_recorder'
#: the process that runs driver, controller and sequencer together (``bringup --compose``)
CONTAINER_NODE = 'axis_container'
DEFAULT_NAMESPACE = '/axis'

# -- topics ---------------------------------------------------------------------------------------
#: sensor_msgs/JointState from the driver, one per servo tick: position = encoder [m],
#: velocity = encoder backward difference [m/s], effort = force applied over the last period [N];
#: a second entry named :data:`LOOP_STATUS` carries the loop's own status (position = the
#: driver's enable token, velocity = its ~/set_zero offset [m]: machine coordinates, in which
#: the travel limits hold, = position + offset; effort = the driver's live force limit [N])
JOINT_STATES = 'joint_states'
#: sensor_msgs/JointState from the controller, exactly one per joint_states sample:
#: effort = force command at the carriage [N]; header.stamp = stamp of the sample it answers;
#: a second entry named :data:`LOOP_STATUS` echoes the token of that sample (effort[1]; position
#: and velocity stay empty)
JOINT_COMMAND = 'joint_command'
#: name of the second entry of joint_states and joint_command. The enable token is a new random
#: integer (1 .. 2**52, exact in a float64) at each enable of the driver, 0 while disabled; the
#: driver takes only commands that echo the current one (one commander per enable period).
LOOP_STATUS = 'loop_status'
#: sensor_msgs/JointState from the sequencer: position = target [m]; header.stamp = the time the
#: target takes effect (reliable, keep-all, transient-local; published ahead of that time);
#: a profiled move (``~/move_to`` far away) also has velocity[0] = its velocity limit [m/s] and
#: effort[0] = its acceleration limit [m/s^2] (JointState has no acceleration field)
SETPOINT = 'setpoint'
#: sensor_msgs/JointState from the controller, one per sample, used as a stamped self-describing
#: record: header.stamp = the joint_states sample's stamp, name = CONTROLLER_STATE_FIELDS,
#: position = their values (SI; velocity and effort empty); PlotJuggler/Foxglove plot it by name.
CONTROLLER_STATE = 'controller_state'
#: std_msgs/Bool from the driver: output enabled (reliable, transient-local; on every change)
ENABLED = 'enabled'
#: diagnostic_msgs/DiagnosticArray from the sequencer, one per step; keys: STEP_EVENT_KEYS
STEP_EVENTS = 'step_events'
#: sensor_msgs/JointState from the sequencer, the numeric twin of each step event (same stamp,
#: published with it): name = the event's numeric keys (STEP_RESULT_FIELDS: SI, as the metrics
#: define them; booleans 1.0/0.0; NaN where a metric is undefined), position = their values;
#: velocity and effort empty. Foxglove and PlotJuggler plot it by name.
STEP_RESULTS = 'step_results'
#: diagnostic_msgs/DiagnosticArray, absolute: every node's status at ~1 Hz
DIAGNOSTICS = '/diagnostics'
#: rosgraph_msgs/Clock from a lockstep driver: t_k of the tick just published (absolute)
CLOCK = '/clock'
#: rcl_interfaces/msg/ParameterEvent, absolute: every node's parameter changes (recorded, so the
#: analysis measures each plan with the parameters in effect at its start)
PARAMETER_EVENTS = '/parameter_events'

#: sensor_msgs/JointState from a *simulated* driver backend (``sim``, or ``can`` with the simulated
#: I/O module), one per tick while the driver's ``publish_true_state`` is on: the carriage's true
#: state, what the encoder reads before noise and quantisation. position = true position [m], in
#: the joint_states frame (the ~/set_zero offset applied); velocity = true velocity [m/s]; effort
#: = pre-rolling friction force [N]; header.stamp = the stamp of the joint_states sample of the
#: same tick. A private topic of the driver node: ``<namespace>/axis_driver/sim/true_state``;
#: published while a reader is matched (checked every 10 ms, like /clock), so it costs nothing
#: per tick otherwise.
SIM_TRUE_STATE = '~/sim/true_state'
#: :data:`SIM_TRUE_STATE` relative to the axis namespace (as the recorder and a bag name it)
SIM_TRUE_STATE_IN_NAMESPACE = DRIVER_NODE + SIM_TRUE_STATE[1:]

TOPIC_TYPES = {
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    JOINT_COMMAND: 'sensor_msgs/msg/JointState',
    SETPOINT: 'sensor_msgs/msg/JointState',
    CONTROLLER_STATE: 'sensor_msgs/msg/JointState',
    ENABLED: 'std_msgs/msg/Bool',
    STEP_EVENTS: 'diagnostic_msgs/msg/DiagnosticArray',
    STEP_RESULTS: 'sensor_msgs/msg/JointState',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    PARAMETER_EVENTS: 'rcl_interfaces/msg/ParameterEvent',
    SIM_TRUE_STATE_IN_NAMESPACE: 'sensor_msgs/msg/JointState',
}

#: what the recorder records by default (relative names resolve in its namespace; a topic
#: without publisher, e.g. the true state of a real axis, is simply not recorded)
RECORDED_TOPICS = (JOINT_STATES, JOINT_COMMAND, SETPOINT, CONTROLLER_STATE, ENABLED, STEP_EVENTS,
                   STEP_RESULTS, DIAGNOSTICS, CLOCK, PARAMETER_EVENTS,
                   SIM_TRUE_STATE_IN_NAMESPACE)

# -- controller_state layout ----------------------------------------------------------------------
#: names of the controller_state values, in order (SI units, the names carry them): the layout of
#: ``AxisController.state_values()``
CONTROLLER_STATE_FIELDS = ('target_m', 'reference_m', 'position_m', 'error_m', 'p_term_n',
                           'i_term_n', 'd_term_n', 'feedforward_n', 'imc_a_pred_m_s2',
                           'imc_a_meas_m_s2', 'imc_error_filtered_m_s2', 'imc_estimate_n',
                           'imc_compensation_n', 'output_n', 'applied_n',
                           # the excitation (~/excite) added to the force output / reference;
                           # appended last, so older indices stay
                           'excitation_n', 'excitation_m')

# -- step_events keys ----------------------------------------------------------------------------
#: key/value pairs of the single DiagnosticStatus of a step event (values are strings; floats
#: are written with repr() so they parse back exactly). Metric keys follow StepMetrics' fields.
STEP_EVENT_KEYS = ('step_id', 'plan_id', 'size_m', 'direction', 'target_m', 'command_stamp_ns',
                   'in_position_stamp_ns', 'controller')


class NodeEntry(NamedTuple):
    """One node of the axis: its label, the executable that runs it and its ROS node name."""

    label: str
    executable: str
    node: str


#: the axis's nodes in start order; ``bringup`` and ``launch/axis.launch.py`` start them from here
NODES = (NodeEntry('driver', 'driver', DRIVER_NODE),
         NodeEntry('controller', 'controller', CONTROLLER_NODE),
         NodeEntry('sequencer', 'step_sequencer', SEQUENCER_NODE),
         NodeEntry('recorder', 'recorder', RECORDER_NODE))
#: the composed process: it runs the nodes of :data:`COMPOSED` (the sequencer unless its
#: ``sequencer`` parameter is false) in one process
CONTAINER = NodeEntry('container', 'axis_container', CONTAINER_NODE)
#: the labels of the nodes the container hosts
COMPOSED = ('driver', 'controller', 'sequencer')

# -- step_events: the window and what arrived (added by the step sequencer) ----------------------
#: further key/values of a step event: kind ('run' | 'step' | 'move'), the end of the metric
#: window [ns] (the window is [command_stamp_ns, window_end_ns)), the samples received in it and
#: those missing, and whether the step timed out or was cut by ~/abort
STEP_EVENT_WINDOW_KEYS = ('kind', 'window_end_ns', 'samples', 'missing_samples', 'timed_out',
                          'aborted')
