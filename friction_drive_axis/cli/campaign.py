"""
``bringup --campaign``: the paper's step campaign on the simulated axis, end to end.

Driver (sim, lockstep), controller, step sequencer and recorder run as separate processes; the
campaign drives them through their services, as a user would with ``ros2 service call`` and
``ros2 param set``: steps of 25 nm and 50 nm, ``updown`` (like the paper's figs. 14/15) and
``reverse``, first with PID alone, then with PID + IMC, then with the shipped default
``pid+friction`` (``--controllers``; each a named mode of ``CONTROLLER_MODES``, switched with
``ros2 param set`` on the controller's mode parameters), with the encoder ``--encoder``.
Everything goes to ``<out>/<timestamp>/campaign.mcap``; then the bag is analyzed (the same code
as ``analyze_bag``) into ``report.html``, the PNG figures and ``metrics.json``, and the terminal
shows per case the delay each mode removed next to its price, the true jitter at rest of every
controller (the simulated backend publishes the carriage's true state and the recorder records
it). Last, unless ``--no-identify``, a short identification phase
(:mod:`~friction_drive_axis.cli.campaign_identification`): the plant's frequency response
through ``~/excite`` and the friction from micrometre reverse steps; the report gains its
frequency-response section and identification table. The report itself is
:mod:`~friction_drive_axis.cli.campaign_report`.
"""

from pathlib import Path
import re
import shutil
import sys
import tempfile
import threading
import time
from typing import Callable, Dict, List, Optional, Sequence, TextIO, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from friction_drive_axis.cli.campaign_identification import run_identification
from friction_drive_axis.cli.campaign_report import CampaignRun, write_report
from friction_drive_axis.cli.common import (EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK,
                                            fail, load_config)
from friction_drive_axis.cli.launcher import bring_up, PROG
from friction_drive_axis.core.config.axis import AxisConfig
from friction_drive_axis.core.config.controller import CONTROLLER_MODES
from friction_drive_axis.core.config.params_file import dump_params_file, with_overrides
from friction_drive_axis.core.steps.plans import step_sizes
from friction_drive_axis.core.steps.report import parse_step_event
from friction_drive_axis.errors import AxisError
from friction_drive_axis.interface import (CONTROLLER_NODE, DIAGNOSTICS, DRIVER_NODE,
                                           RECORDER_NODE, SEQUENCER_NODE, STEP_EVENTS)
from friction_drive_axis.nodes.graph_client import GraphClient
from friction_drive_axis.nodes.qos import DIAGNOSTICS_QOS, STEP_EVENTS_QOS
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import SetBool, Trigger

BAG_FILE = 'campaign.mcap'
#: the controller modes a campaign runs by default, in order (``--controllers``)
CONTROLLERS = ('pid', 'pid+imc', 'pid+friction')
#: the mode the identification phase runs with (today's IMC)
IDENTIFICATION_MODE = 'pid+imc'
#: the campaign stalled when the driver's tick count did not move for this long (wall) [s]: a
#: lockstep run may be slow on a loaded machine, never judged by a deadline, only by progress
STALL_S = 60.0
#: wall time between the last step event and closing the bag [s]
DRAIN_S = 1.0


class CampaignStopped(Exception):
    """The campaign ended early: interrupted, the axis faulted, or the loop stalled."""

    def __init__(self, reason: str, code: int = EXIT_FAILURE) -> None:
        self.code = code
        super().__init__(reason)


def campaign_runs(sizes_m: Sequence[float], patterns: Sequence[str], steps: int,
                  dwell_s: float, controllers: Sequence[str] = CONTROLLERS
                  ) -> List[CampaignRun]:
    """Return the runs: every size and pattern with each controller mode in turn."""
    for c in controllers:
        if c not in CONTROLLER_MODES:
            raise ValueError(f'unknown controller mode {c!r}: one of {tuple(CONTROLLER_MODES)}')
    return [CampaignRun(c, p, s, steps, dwell_s)
            for c in controllers for s in sizes_m for p in patterns]


def campaign_config(base: AxisConfig, out_dir: Path, bag_name: str) -> AxisConfig:
    """Return the parameters of a campaign: lockstep sim axis, recorder into the run folder."""
    return with_overrides(base, {
        'shared.clock_mode': 'lockstep',
        'driver.backend': 'sim',
        # lockstep sim time stops while a process is descheduled: a loaded host can stall one
        # for more than the default 0.1 s, which would (correctly) fault a real axis
        'driver.watchdog_timeout_s': max(base.driver.watchdog_timeout_s, 1.0),
        # tick 0 waits for the controller, the sequencer and the recorder: discovery can take
        # seconds, and a recorder matched late misses the first plan's samples
        'driver.start_subscribers': max(base.driver.start_subscribers, 3),
        'recorder.output_dir': str(out_dir),
        'recorder.bag_name': bag_name,
        'recorder.file_name': BAG_FILE,
    })


def prepare(base: AxisConfig, out_root: Path, work_dir: Path) -> Tuple[Path, Path]:
    """
    Choose ``<out_root>/<timestamp>/`` (the recorder creates it) and write the parameters file.

    :param work_dir: where the parameters file goes until the run folder exists.
    :returns: (run folder, parameters file).
    """
    stamp = time.strftime('%Y%m%d_%H%M%S')
    run_dir = out_root / stamp
    suffix = 1
    while run_dir.exists():
        run_dir = out_root / f'{stamp}_{suffix}'
        suffix += 1
    out_root.mkdir(parents=True, exist_ok=True)
    params = work_dir / 'params.yaml'
    dump_params_file(campaign_config(base, out_root, run_dir.name), params)
    return run_dir, params


class CampaignJob:
    """
    The campaign as a ``bringup`` job: runs every plan through the nodes' services.

    :param runs: the plans, in order.
    :param namespace: namespace of the nodes.
    :param say: prints one progress line.
    """

    def __init__(self, runs: Sequence[CampaignRun], namespace: str,
                 say: Callable[[str], None], identify: bool = False) -> None:
        self.runs = list(runs)
        self.ns = namespace.rstrip('/')
        self.say = say
        #: plan id the sequencer gave each run
        self.plan_ids: Dict[int, CampaignRun] = {}
        #: why the campaign ended early ('' when it completed)
        self.stopped = ''
        self._ticks: Optional[int] = None
        self.identify = identify
        #: plan ids of the identification phase (not part of the case table)
        self.identification_plans: List[int] = []
        self._controller: Dict[str, str] = {}
        self._diagnostics: List[DiagnosticArray] = []
        self._progress_s = time.monotonic()

    def _name(self, node: str, service: str = '') -> str:
        return f'{self.ns}/{node}' + (f'/{service}' if service else '')

    def __call__(self, group, stop: threading.Event) -> int:
        """Run the campaign; return the exit code (0 when every plan completed)."""
        client = GraphClient(int(group.env['ROS_DOMAIN_ID']), 'campaign')
        try:
            return self._run(client, stop)
        except CampaignStopped as err:
            self.stopped = str(err)
            self.say(f'campaign stopped: {err}')
            return err.code
        except (TimeoutError, RuntimeError, ValueError) as err:
            self.stopped = f'failed: {err}'
            self.say(f'campaign failed: {err}')
            return EXIT_FAILURE
        finally:
            client.close()

    def _check_progress(self, stop: threading.Event, diagnostics: List[DiagnosticArray]) -> None:
        """
        Raise CampaignStopped on an interrupt, a driver fault, or no sim-time progress.

        Progress is the driver's tick count on /diagnostics: sim time, however slowly it runs.
        """
        if stop.is_set():
            raise CampaignStopped('interrupted (Ctrl-C or SIGTERM)', EXIT_INTERRUPTED)
        driver = self._name(DRIVER_NODE)
        controller = self._name(CONTROLLER_NODE)
        while diagnostics:
            for status in diagnostics.pop(0).status:
                if status.name == controller:
                    self._controller = {kv.key: kv.value for kv in status.values}
                if status.name != driver:
                    continue
                values = {kv.key: kv.value for kv in status.values}
                if values.get('fault'):
                    raise CampaignStopped(f'the axis faulted: {values["fault"]}')
                ticks = int(values.get('ticks', '0') or 0)
                if ticks != self._ticks:
                    self._ticks, self._progress_s = ticks, time.monotonic()
        if time.monotonic() - self._progress_s > STALL_S:
            raise CampaignStopped(f'stalled: the driver made no tick for {STALL_S:g} s')

    def _run(self, client: GraphClient, stop: threading.Event) -> int:
        events: List[DiagnosticArray] = []
        client.node.create_subscription(DiagnosticArray, self._name(STEP_EVENTS), events.append,
                                        STEP_EVENTS_QOS)
        diagnostics = self._diagnostics
        client.node.create_subscription(DiagnosticArray, DIAGNOSTICS, diagnostics.append,
                                        DIAGNOSTICS_QOS)
        for node, service, srv in ((SEQUENCER_NODE, 'run', Trigger),
                                   (CONTROLLER_NODE, 'set_parameters', SetParameters),
                                   (DRIVER_NODE, 'enable', SetBool),
                                   (RECORDER_NODE, 'stop', Trigger)):
            client.wait_for_service(srv, self._name(node, service), timeout_s=60.0)
        self._check(client.call_service(SetBool, self._name(DRIVER_NODE, 'enable'),
                                        SetBool.Request(data=True)), 'enable the driver')
        seen = 0
        self._progress_s = time.monotonic()
        for index, run in enumerate(self.runs, 1):
            self._check_progress(stop, diagnostics)
            self._set_mode(client, run.controller)
            results = client.set_parameters(self._name(SEQUENCER_NODE), {
                'pattern': run.pattern, 'step_size_m': run.size_m, 'steps': run.steps,
                'dwell_s': run.dwell_s})
            for r in results:
                if not r.successful:
                    raise RuntimeError(f'the sequencer refused the plan: {r.reason}')
            reply = self._check(client.call_service(Trigger, self._name(SEQUENCER_NODE, 'run'),
                                                    Trigger.Request()), 'start the plan')
            match = re.search(r'plan (\d+)', reply.message)
            plan_id = int(match.group(1)) if match else -1
            self.plan_ids[plan_id] = run
            self.say(f'run {index}/{len(self.runs)}: {run.label}, {run.step_count} steps '
                     f'({reply.message})')
            done = 0
            while done < run.step_count:
                try:
                    self._check_progress(stop, diagnostics)
                except CampaignStopped as err:
                    raise CampaignStopped(f'{err} ({run.label}: {done} of {run.step_count} '
                                          'steps reported)', err.code) from None
                client.spin_until(lambda: len(events) > seen, 0.2)
                while seen < len(events):
                    status = events[seen].status[0]
                    report = parse_step_event({kv.key: kv.value for kv in status.values})
                    seen += 1
                    if report.plan_id == plan_id:
                        done += 1
                        self.say(f'  {run.label} step {done}/{run.step_count}: '
                                 f'{events[seen - 1].status[0].message}')
        if self.identify:  # last: its micrometre moves would disturb the nanometre steps
            self._set_mode(client, IDENTIFICATION_MODE)

            def wait_plan(plan_id: int, count: int) -> None:
                def reported() -> int:
                    return sum(parse_step_event({kv.key: kv.value for kv in e.status[0].values}
                                                ).plan_id == plan_id for e in events)
                while reported() < count:
                    self._check_progress(stop, diagnostics)
                    client.spin_until(lambda: False, 0.2)
            self.identification_plans = run_identification(
                self, client, stop, lambda: self._controller, wait_plan)
        # the last step's event comes right after its window: give the recorder time to write
        # the samples still queued for it before the bag is closed
        client.spin_until(lambda: False, DRAIN_S)
        reply = self._check(client.call_service(Trigger, self._name(RECORDER_NODE, 'stop'),
                                                Trigger.Request()), 'close the bag')
        self.say(f'recorder: {reply.message}')
        return EXIT_OK

    def _set_mode(self, client: GraphClient, mode: str) -> None:
        """Switch the controller to the named mode (its parameters, as ``ros2 param set``)."""
        for r in client.set_parameters(self._name(CONTROLLER_NODE), CONTROLLER_MODES[mode]):
            if not r.successful:
                raise RuntimeError(f'the controller refused the mode {mode}: {r.reason}')

    @staticmethod
    def _check(response, what: str):
        if not response.success:
            raise RuntimeError(f'could not {what}: {response.message}')
        return response


def run_campaign(args, out: TextIO = sys.stdout) -> int:
    """
    Prepare the run folder, bring the nodes up with the campaign as job, then report.

    :param args: ``bringup``'s parsed arguments (``--campaign`` and its options).
    :returns: the exit code: 0 when every plan ran and the report was written.
    """
    try:
        base = load_config(args.params)
        if getattr(args, 'encoder', None):
            base = with_overrides(base, {'shared.encoder.preset': args.encoder})
        controllers = [c.strip() for c in getattr(args, 'controllers', ','.join(CONTROLLERS)
                                                  ).split(',') if c.strip()]
        sizes = [float(s) for s in args.sizes.split(',') if s.strip()]
        patterns = [p.strip() for p in args.patterns.split(',') if p.strip()]
        runs = campaign_runs(sizes, patterns, args.steps, args.dwell, controllers)
        for run in runs:  # refuse a bad plan before anything starts
            step_sizes(run.pattern, run.size_m, run.steps)
    except (AxisError, OSError, ValueError) as err:
        return fail(PROG, f'cannot run the campaign: {err}')
    work_dir = Path(tempfile.mkdtemp(prefix='campaign-'))
    run_dir, params = prepare(base, Path(args.out), work_dir)
    args.params = [str(params)]  # the merged files (the run folder keeps it)
    args.record = True
    started = time.monotonic()

    def say(line: str) -> None:
        out.write(f'[campaign] {line}\n')
        out.flush()
    say(f'{len(runs)} runs into {run_dir}')
    job = CampaignJob(runs, args.namespace, say, not getattr(args, 'no_identify', False))
    code = bring_up(args, job=job, out=out)
    if run_dir.is_dir():
        shutil.move(str(params), run_dir / 'params.yaml')
    shutil.rmtree(work_dir, ignore_errors=True)
    partial = code != EXIT_OK
    if partial:
        say(f'stopped with exit code {code}: {job.stopped or "a node exited"}')
    if not any(run_dir.glob('*.mcap')):
        say(f'nothing was recorded; no report (run folder {run_dir})')
        return code if partial else EXIT_FAILURE
    say('analyzing the bag' + (' (what was recorded before the stop)' if partial else '') + ' ...')
    try:
        write_report(run_dir, job.plan_ids, out, job.identification_plans)
    except (AxisError, OSError) as err:
        return fail(PROG, f'cannot analyze {run_dir}: {err}', code if partial else EXIT_FAILURE)
    say(f'report{" (partial)" if partial else ""}: {run_dir / "report.html"}, metrics: '
        f'{run_dir / "metrics.json"} ({time.monotonic() - started:.0f} s)')
    return code
