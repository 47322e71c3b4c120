"""Helpers of the recorder and bag tests: parameters files, the fixture publisher, bag reading."""

from pathlib import Path
import sys
import time
from typing import Any, Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray
import yaml

FIXTURE = Path(__file__).with_name('fixture_axis_publisher.py')
NAMESPACE = '/axis'
RECORDER = f'{NAMESPACE}/mcap_recorder'


def recorder_params(graph: Any, output_dir: Path, **recorder: Any) -> Path:
    """Write a parameters file with the shared section and the given recorder settings."""
    tree = {'/**': {'ros__parameters': {'rate_hz': 2000.0}},
            '/**/mcap_recorder': {'ros__parameters': {'output_dir': str(output_dir),
                                                      **recorder}}}
    path = graph.work_dir / f'recorder_{len(graph.procs)}.yaml'
    path.write_text(yaml.safe_dump(tree), encoding='utf-8')
    return path


def spawn_fixture(graph: Any, *args: str) -> Any:
    """Start the fixture axis publisher in the axis namespace."""
    return graph.spawn([sys.executable, str(FIXTURE), *args], namespace=NAMESPACE)


def wait_for_output(graph: Any, proc: Any, text: str, timeout_s: float = 30.0) -> str:
    """Wait until ``proc`` printed ``text``; return its output."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        out = graph.output(proc)
        if text in out:
            return out
        if proc.poll() is not None:
            raise AssertionError(f'process exited ({proc.returncode}) before printing {text!r}:'
                                 f'\n{out}')
        time.sleep(0.05)
    raise TimeoutError(f'no {text!r} after {timeout_s} s:\n{graph.output(proc)}')


def recorder_status(client: Any, received: list, key: str, minimum: int,
                    timeout_s: float = 20.0) -> Dict[str, str]:
    """Spin until a recorder /diagnostics status has ``key`` >= ``minimum``; return its values."""
    def status() -> Optional[Dict[str, str]]:
        for array in reversed(received):
            for s in array.status:
                if s.name == RECORDER:
                    return {kv.key: kv.value for kv in s.values}
        return None

    def ready() -> bool:
        values = status()
        return values is not None and int(values.get(key, '0') or 0) >= minimum

    if not client.spin_until(ready, timeout_s):
        raise TimeoutError(f'recorder diagnostics never showed {key} >= {minimum}: {status()}')
    return status()


def subscribe_diagnostics(client: Any) -> list:
    """Subscribe the client to /diagnostics; return the list the arrays go to."""
    return client.subscribe(DiagnosticArray, '/diagnostics', depth=100)
