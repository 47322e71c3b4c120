"""
Helpers for the driver/controller node tests: parameters, deep recorders, diagnostics, plans.

Everything here runs on top of ``ros_harness`` (a leased domain, separate processes, rclpy
clients as ``ros2 service call`` / ``ros2 param set`` would use).
"""

from dataclasses import dataclass
import os
from pathlib import Path
import time
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis import cdr
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.params_file import (dump_params_file, load_params_file,
                                                         with_overrides)
from friction_drive_axis.core.control.controller import AxisController
from friction_drive_axis.core.control.setpoints import SetpointSchedule
from friction_drive_axis.core.plant.model import FrictionDrivePlant
from friction_drive_axis.core.simulation.closed_loop import simulate, SimulationResult
from friction_drive_axis.core.steps.plans import StepPlan
from friction_drive_axis.nodes import messages
from friction_drive_axis.nodes.qos import DEEP_READER_QOS, ENABLED_QOS, SETPOINT_QOS
from friction_drive_axis.share import config_path
import numpy as np
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import SetBool, Trigger

NS = '/axis'
#: the longest wait for a loop event in a node test [s]. A wait ends as soon as its condition
#: holds; this long only because the test process itself (a Python reader of the 2 kHz states
#: at normal priority) is starved on a loaded host and sees events tens of seconds late
WAIT_S = 120.0


#: tests run at normal priority (the shipped file asks for SCHED_FIFO in realtime): only a
#: test of the scheduling options, or a realtime safety test (:func:`axis_config` with
#: ``shipped_realtime``), keeps the shipped ones
NORMAL_PRIORITY = {f'{section}.realtime.priority': 0
                   for section in ('driver', 'controller', 'container')}


def axis_config(overrides: Mapping[str, Any], shipped_realtime: bool = False) -> AxisConfig:
    """
    Return config/axis_sim.yaml with dotted overrides (``{'driver.start_enabled': True}``).

    Every ``realtime.priority`` is 0 (normal scheduling) unless ``overrides`` sets it.

    :param shipped_realtime: keep the shipped ``realtime.*`` (SCHED_FIFO servo processes), as a
        user runs a realtime graph: a servo process at normal priority on a loaded host is
        descheduled for 0.1-0.8 s at times, which a wall-clock watchdog rightly takes for a
        loss of commands (issue 13 finding 9).
    """
    return with_overrides(load_params_file(config_path('axis_sim.yaml')),
                          {**({} if shipped_realtime else NORMAL_PRIORITY), **overrides})


def realtime_report(values: Mapping[str, str]) -> str:
    """Return what a servo process's ``rt.*`` diagnostics say applies, in one line."""
    keys = ('rt.priority', 'rt.process_priority', 'rt.refused')
    return ', '.join(f'{k[3:]} {values[k]}' for k in keys if values.get(k))


def write_config(config: AxisConfig, path: Path) -> Path:
    """Write ``config`` as a parameters file the nodes (and ``simulate``) read."""
    dump_params_file(config, path)
    return path


class Recorder:
    """
    A deep (reliable, keep-all) raw subscription: every sample kept, decoded on demand.

    Raw bytes keep the in-test callback cheap, so the test never throttles the loop it watches.
    """

    def __init__(self, client, msg_type: Any, topic: str) -> None:
        self.msg_type = msg_type
        self.raw: List[Tuple[float, bytes]] = []
        self.sub = client.node.create_subscription(
            msg_type, topic, lambda data: self.raw.append((time.monotonic(), data)),
            DEEP_READER_QOS, raw=True)

    def __len__(self) -> int:
        """Return the number of samples received."""
        return len(self.raw)

    def messages(self, start: int = 0) -> List[Any]:
        """Return the samples from index ``start`` on, decoded."""
        return [deserialize_message(data, self.msg_type) for _, data in self.raw[start:]]

    def timed(self, start: int = 0) -> List[Tuple[float, Any]]:
        """Return ``(arrival monotonic time, message)`` from index ``start`` on."""
        return [(t, deserialize_message(data, self.msg_type)) for t, data in self.raw[start:]]

    def last_stamp_ns(self) -> Optional[int]:
        """Return the stamp of the last JointState received (None: none yet)."""
        return cdr.decode_first(self.raw[-1][1], 0)[0] if self.raw else None

    def column(self, field: str, start: int = 0, stop: Optional[int] = None
               ) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return ``(stamps_ns, values)`` of element 0 of ``field`` in samples ``start:stop``.

        ``field`` is position, velocity or effort; decoded by the fast CDR codec.
        """
        index = ('position', 'velocity', 'effort').index(field)
        pairs = [cdr.decode_first(data, index) for _, data in self.raw[start:stop]]
        return (np.array([p[0] for p in pairs], dtype=np.int64),
                np.array([np.nan if p[1] is None else p[1] for p in pairs]))

    def tokens(self, start: int = 0, stop: Optional[int] = None) -> np.ndarray:
        """
        Return the driver's enable token of the joint_states samples ``start:stop``.

        The token is the ``loop_status`` entry's position: new at each enable, 0 while the
        driver is disabled (so 0 marks the states published with the output off).
        """
        decode = cdr.JointStateDecoder()
        positions = [decode(data).position for _, data in self.raw[start:stop]]
        return np.array([p[1] if len(p) > 1 else np.nan for p in positions])

    def find(self, field: str, predicate: Callable[[float], bool], start: int = 0,
             entry: int = 0) -> Callable[[], Optional[int]]:
        """
        Return a poll function giving the index of the first sample whose field matches.

        The function scans new samples (from ``start``) for one whose ``field[entry]``
        satisfies ``predicate`` and returns its index (None until one arrives). Incremental:
        each sample is decoded once, so it can be polled from ``spin_until``. ``entry`` 1 is
        the driver's ``loop_status`` (position: the enable token, 0 while disabled).
        """
        index = ('position', 'velocity', 'effort').index(field)
        state = {'next': start, 'found': None}
        decode = cdr.JointStateDecoder()

        def value_of(data: bytes) -> Optional[float]:
            if entry == 0:
                return cdr.decode_first(data, index)[1]
            values = decode(data)[3 + index]
            return values[entry] if len(values) > entry else None

        def scan() -> Optional[int]:
            raw = self.raw
            while state['found'] is None and state['next'] < len(raw):
                value = value_of(raw[state['next']][1])
                if value is not None and predicate(value):
                    state['found'] = state['next']
                state['next'] += 1
            return state['found']
        return scan


def by_stamp(msgs: Sequence[JointState]) -> Dict[int, JointState]:
    """Index samples by stamp [ns]; a re-published duplicate must equal the first copy."""
    out: Dict[int, JointState] = {}
    for msg in msgs:
        t = messages.stamp_to_ns(msg.header.stamp)
        if t in out:
            first = out[t]
            assert (list(first.position), list(first.effort)) == (
                list(msg.position), list(msg.effort)), f'two different samples stamped {t}'
            continue
        out[t] = msg
    return out


def tick_arrays(msgs: Sequence[JointState], period_ns: int, ticks: int, field: str
                ) -> np.ndarray:
    """
    Return ``field[0]`` of the samples stamped ``k * period_ns``, k = 0 .. ticks-1.

    :raises AssertionError: a tick is missing or a stamp is not on the tick grid.
    """
    indexed = by_stamp(msgs)
    off_grid = [t for t in indexed if t % period_ns]
    assert not off_grid, f'stamps off the tick grid: {off_grid[:5]}'
    missing = [k for k in range(ticks) if k * period_ns not in indexed]
    assert not missing, f'{len(missing)} ticks missing, first {missing[:5]}'
    return np.array([getattr(indexed[k * period_ns], field)[0] for k in range(ticks)])


class EnabledMonitor(list):
    """The driver's latched ``enabled`` values as received (a list), with arrival times."""

    def __init__(self, client, namespace: str = NS) -> None:
        super().__init__()
        self.times: List[float] = []
        client.node.create_subscription(Bool, f'{namespace}/enabled', self._on, ENABLED_QOS)

    def _on(self, msg: Bool) -> None:
        self.times.append(time.monotonic())
        self.append(msg.data)


def subscribe_enabled(client, namespace: str = NS) -> EnabledMonitor:
    """Subscribe to the driver's latched ``enabled``; return the values received (a list)."""
    return EnabledMonitor(client, namespace)


def publish_setpoints(client, topic: str, setpoints: Sequence[Tuple[int, float]],
                      joint_name: str = 'axis'):
    """Publish ``(effective_ns, target_m)`` set-points (reliable, keep-all, transient-local)."""
    pub = client.node.create_publisher(JointState, topic, SETPOINT_QOS)
    for t_ns, target in setpoints:
        pub.publish(messages.setpoint(t_ns, target, joint_name))
    return pub


def publish_plan(client, topic: str, plan: StepPlan, joint_name: str = 'axis'):
    """Publish every set-point of ``plan`` (reliable, keep-all, transient-local)."""
    return publish_setpoints(client, topic, [(s.time_ns, s.target_m) for s in plan.steps],
                             joint_name)


class Diagnostics:
    """Every /diagnostics status received, by status name."""

    def __init__(self, client) -> None:
        self.client = client
        self.statuses: List[Tuple[float, Any]] = []
        client.node.create_subscription(DiagnosticArray, '/diagnostics', self._on, 100)

    def _on(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        self.statuses.extend((now, s) for s in msg.status)

    def latest(self, name: str, since: float = 0.0) -> Optional[Dict[str, str]]:
        """Return the key/values of the last status named ``name`` received after ``since``."""
        for received, status in reversed(self.statuses):
            if received < since:
                return None
            if status.name == name:
                values = messages.diagnostic_values(status)
                values['_message'] = status.message
                return values
        return None

    def wait(self, name: str, predicate: Callable[[Dict[str, str]], bool],
             timeout_s: float = 15.0, since: float = 0.0) -> Dict[str, str]:
        """Spin until the last status named ``name`` (after ``since``) satisfies ``predicate``."""
        def ok() -> bool:
            values = self.latest(name, since)
            return values is not None and predicate(values)
        if not self.client.spin_until(ok, timeout_s):
            raise TimeoutError(f'diagnostics of {name} never satisfied the condition; last: '
                               f'{self.latest(name)}')
        return self.latest(name, since)


@dataclass
class LockstepRun:
    """A lockstep run of driver + controller and the offline simulation it must equal."""

    sim: SimulationResult
    period_ns: int
    client: Any
    diagnostics: Diagnostics
    controller: Any
    driver: Any
    recorders: Dict[str, Recorder]

    def tick_arrays(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return position, applied force (joint_states) and command (joint_command) per tick.

        :raises AssertionError: a tick of the simulation is missing (see :func:`tick_arrays`).
        """
        states = self.recorders['joint_states'].messages()
        commands = self.recorders['joint_command'].messages()
        ticks = self.sim.ticks
        return (tick_arrays(states, self.period_ns, ticks, 'position'),
                tick_arrays(states, self.period_ns, ticks, 'effort'),
                tick_arrays(commands, self.period_ns, ticks, 'effort'))


def start_lockstep_run(graph, config: AxisConfig, plan: StepPlan, params_name: str,
                       topics: Sequence[str] = ('joint_states', 'joint_command'),
                       composed: bool = False) -> LockstepRun:
    """
    Simulate ``plan`` offline, then start it on the graph the sequencer's way.

    The set-points are published (reliable, keep-all, transient-local) to a controller that
    holds all of them before deep recorders of ``topics`` subscribe and the driver starts (in
    lockstep, with ``driver.start_subscribers`` counting this client, they see t = 0).

    :param params_name: the parameters file written into the graph's work folder.
    :param composed: driver and controller in one ``axis_container`` process (started before
        the recorders subscribe: its driver waits for them, ``start_subscribers``).
    """
    sim = simulate(config, plan)
    params = write_config(config, graph.work_dir / params_name)
    client = graph.client()
    diagnostics = Diagnostics(client)
    publish_plan(client, f'{NS}/setpoint', plan)
    if composed:
        recorders = {t: Recorder(client, JointState, f'{NS}/{t}') for t in topics}
        container = graph.spawn('axis_container', params, namespace=NS)
        return LockstepRun(sim, config.shared.period_ns, client, diagnostics, container,
                           container, recorders)
    controller = graph.spawn('controller', params, namespace=NS)
    diagnostics.wait(f'{NS}/axis_controller',
                     lambda v: v['setpoints_pending'] == str(len(plan.steps)), 30.0)
    recorders = {t: Recorder(client, JointState, f'{NS}/{t}') for t in topics}
    driver = graph.spawn('driver', params, namespace=NS)
    return LockstepRun(sim, config.shared.period_ns, client, diagnostics, controller, driver,
                       recorders)


def trigger(client, name: str) -> Trigger.Response:
    """Call a Trigger service."""
    return client.call_service(Trigger, name, Trigger.Request())


def set_bool(client, name: str, value: bool) -> SetBool.Response:
    """Call a SetBool service."""
    return client.call_service(SetBool, name, SetBool.Request(data=value))


def cpu_s(pid: int) -> float:
    """Return user + system CPU time of a process [s] (from ``/proc/PID/stat``)."""
    with open(f'/proc/{pid}/stat', encoding='ascii') as stat:
        fields = stat.read().rsplit(') ', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def spin_for(client, seconds: float) -> None:
    """Spin the client for a while (so its subscriptions keep up)."""
    client.spin_until(lambda: False, seconds)


def reference_run(config: AxisConfig, plan: StepPlan,
                  events: Sequence[Tuple[int, Callable[[Any, Any, float], None]]] = ()
                  ) -> Dict[str, np.ndarray]:
    """
    Run the lockstep loop of ``core.simulation.closed_loop.simulate`` with changes at given ticks.

    ``events`` are ``(tick, fn(ctrl, schedule, y))``, applied at the sample boundary before
    that tick's update, in the order the controller node applies queued changes. Returns the
    per-tick ``y_m`` and ``command_n``. With no events it equals ``simulate`` (tested).
    """
    shared = config.shared
    plant = FrictionDrivePlant(config.driver.plant, shared)
    ctrl = AxisController(shared, config.controller)
    schedule = SetpointSchedule()
    for step in plan.steps:
        schedule.push(step.time_ns, step.target_m)
    at = {}
    for tick, fn in events:
        at.setdefault(tick, []).append(fn)
    ticks = plan.end_ns // shared.period_ns
    y_m, command_n = np.zeros(ticks), np.zeros(ticks)
    for k in range(ticks):
        y = plant.output()
        for fn in at.get(k, ()):
            fn(ctrl, schedule, y)
        if k == 0:
            ctrl.reset(y)
        target = schedule.advance(k * shared.period_ns)
        u = ctrl.update(y, ctrl.target_m if target is None else target)
        y_m[k], command_n[k] = y, u
        plant.apply(u)
    return {'y_m': y_m, 'command_n': command_n}


def first_difference(a: np.ndarray, b: np.ndarray) -> Optional[int]:
    """Return the first index where two arrays differ (None: equal)."""
    diff = np.nonzero(np.asarray(a) != np.asarray(b))[0]
    return int(diff[0]) if len(diff) else None


@dataclass
class RunningLoop:
    """A driver and a controller started by a test, and the test client's readers of them."""

    params: Path
    client: Any
    diagnostics: Diagnostics
    enabled: EnabledMonitor
    states: Recorder
    controller: Any
    driver: Any


def start_loop(ros_graph, config: AxisConfig, name: str, timeout_s: float = WAIT_S
               ) -> RunningLoop:
    """
    Write ``config`` as ``<name>.yaml``, start the controller then the driver in :data:`NS`.

    Returns once the driver's output is on and 2000 ``joint_states`` samples arrived (the
    controller's own discovery of them may still lag: wait on its diagnostics for that).

    In realtime the driver starts once the controller is up (its first ``/diagnostics``): a
    realtime driver runs its 2 kHz loop from its first second on, and with the shipped
    ``realtime.*`` it runs at SCHED_FIFO, so on a loaded host a controller started beside it
    can take over 40 s to import (seen beside two busy processes), which measures the host.
    """
    params = write_config(config, ros_graph.work_dir / f'{name}.yaml')
    client = ros_graph.client()
    diagnostics = Diagnostics(client)
    enabled = subscribe_enabled(client)
    states = Recorder(client, JointState, f'{NS}/joint_states')
    controller = ros_graph.spawn('controller', params, namespace=NS)
    if config.shared.clock_mode == 'realtime':
        diagnostics.wait(f'{NS}/axis_controller', lambda values: True, timeout_s)
    driver = ros_graph.spawn('driver', params, namespace=NS)
    assert client.spin_until(lambda: enabled and enabled[-1] and len(states) > 2000,
                             timeout_s), (
        f'enabled {list(enabled)}, {len(states)} states; driver '
        f'{diagnostics.latest(f"{NS}/axis_driver")}\n{ros_graph.output(driver)[-1500:]}\n'
        f'{ros_graph.output(controller)[-1500:]}')
    return RunningLoop(params, client, diagnostics, enabled, states, controller, driver)
