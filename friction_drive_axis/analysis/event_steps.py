"""
The steps of a recorded run as the sequencer reported them on ``step_events``.

Each event is one step with its plan, window, controller and live metrics. Events are grouped
into plans by plan id within a time base and a sequencer generation (a restarted sequencer
numbers its steps and plans from 1 again); a plan with step ids missing is kept, with a note.
"""

from typing import Dict, List, Sequence, Tuple

from friction_drive_axis.analysis.recorded import RecordedRun
from friction_drive_axis.analysis.time_bases import segment_of, Signals
from friction_drive_axis.core.steps.report import parse_step_event, StepReport


def plans_from_events(run: RecordedRun, signals: Sequence[Signals], notes: List[str]
                      ) -> List[Tuple[int, List[StepReport]]]:
    """
    Return ``(time base, the plan's step reports)`` per plan, in the order the plans started.

    :param notes: gets a sentence for every event skipped and every plan with steps missing.
    """
    groups: Dict[Tuple[int, int, int], List[StepReport]] = {}
    generation, last_id = 0, 0
    for event in run.step_events:  # in receive order
        try:
            report = parse_step_event(event.values)
        except (ValueError, TypeError) as err:
            notes.append(f'step event at {event.stamp_ns} ns not understood ({err}); skipped')
            continue
        if report.step_id <= last_id:
            generation += 1  # the sequencer restarted: its plan ids start again
        last_id = report.step_id
        seg = segment_of(signals, report.command_stamp_ns, event.log_ns)
        if seg is None:
            notes.append(f'step {report.step_id} (plan {report.plan_id}) lies outside the '
                         'recorded joint_states; skipped')
            continue
        groups.setdefault((seg, generation, report.plan_id), []).append(report)
    out = []
    for (seg, _, _), reports in sorted(groups.items(), key=lambda kv: min(
            r.command_stamp_ns for r in kv[1])):
        reports.sort(key=lambda r: r.step_id)
        ids = [r.step_id for r in reports]
        if ids != list(range(ids[0], ids[0] + len(ids))):
            notes.append(f'plan {reports[0].plan_id}: step events missing (steps {ids}); the '
                         'step after a missing one is measured as a first step')
        out.append((seg, reports))
    return out
