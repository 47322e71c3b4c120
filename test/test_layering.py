"""
The package's layering as a tested contract, and one definition for each shared fact.

The contracts are in ``.importlinter`` (import-linter): imports only point down the layers, the
core's subjects are layered, the node roles are independent, the ROS-free modules import no
rclpy, and no two sibling modules or packages import each other. The same contracts are run on
copies of the package with a deliberate violation, so a contract that could not fail would
fail here. The hardware registry imports its backends by name (``importlib``), which a static
import graph cannot see: its targets are checked against the layers separately.
"""

import ast
from pathlib import Path
import shutil
import subprocess
import sys

from friction_drive_axis import interface
from friction_drive_axis.core.config.recorder import COMPRESSIONS
from friction_drive_axis.hardware.registry import BACKENDS
import pytest

pytest.importorskip('importlinter', reason='import-linter is a test dependency')
ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / 'friction_drive_axis'
CONFIG = ROOT / '.importlinter'
LINT = [sys.executable, '-c', 'import sys; from importlinter.cli import lint_imports_command; '
        'sys.exit(lint_imports_command())']


def lint(package_parent: Path) -> subprocess.CompletedProcess:
    """Run every contract on the package found under ``package_parent``."""
    env = {'PYTHONPATH': str(package_parent), 'PATH': '/usr/bin:/bin'}
    return subprocess.run([*LINT, '--config', str(CONFIG), '--no-cache'], cwd=package_parent,
                          env=env, capture_output=True, text=True, timeout=300)


def test_the_package_keeps_every_contract():
    result = lint(ROOT)
    assert result.returncode == 0, result.stdout[-4000:] + result.stderr[-2000:]
    assert 'BROKEN' not in result.stdout and result.stdout.count('KEPT') >= 6


@pytest.mark.parametrize('module, line, contract', [
    ('core/steps/plans.py', 'import friction_drive_axis.nodes.qos', 'point down'),
    ('bag/reader.py', 'import friction_drive_axis.analysis.recorded', 'point down'),
    ('nodes/driver/servo_loop.py', 'import friction_drive_axis.nodes.driver.node',
     'No import cycle'),
    ('nodes/controller/node.py', 'import friction_drive_axis.nodes.driver.servo_loop',
     'talk over topics'),
    ('core/plant/model.py', 'import rclpy', 'without ROS'),
])
def test_a_deliberate_violation_breaks_its_contract(tmp_path, module, line, contract):
    copy = tmp_path / 'friction_drive_axis'
    shutil.copytree(PACKAGE, copy, ignore=shutil.ignore_patterns('__pycache__', '*.so'))
    target = copy / module
    target.write_text(target.read_text(encoding='utf-8') + f'\n{line}  # noqa\n',
                      encoding='utf-8')
    result = lint(tmp_path)
    assert result.returncode != 0, result.stdout[-2000:]
    broken = [ln for ln in result.stdout.splitlines() if ln.endswith('BROKEN')]
    assert any(contract in ln for ln in broken), result.stdout[-3000:]


def test_the_lazy_registry_only_names_backends_of_the_hardware_layer():
    for name, (module, cls) in BACKENDS.items():
        assert module.startswith('friction_drive_axis.hardware.'), (name, module)
        path = PACKAGE.joinpath(*module.split('.')[1:]).with_suffix('.py')
        tree = ast.parse(path.read_text(encoding='utf-8'))
        assert cls in {n.name for n in tree.body if isinstance(n, ast.ClassDef)}, (name, cls)


def _constants(tree: ast.AST):
    """Yield the string and number constants of a module that are not docstrings."""
    docstrings = {id(node.body[0].value) for node in ast.walk(tree)
                  if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef,
                                       ast.AsyncFunctionDef))
                  and node.body and isinstance(node.body[0], ast.Expr)
                  and isinstance(node.body[0].value, ast.Constant)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and id(node) not in docstrings:
            yield node


def _modules():
    for path in sorted(PACKAGE.rglob('*.py')):
        yield path.relative_to(PACKAGE).as_posix(), ast.parse(path.read_text(encoding='utf-8'))


def test_each_shared_constant_has_exactly_one_definition():
    # topic names (but 'enabled', a common word) and message types: in interface.py only
    topic_words = (set(interface.TOPIC_TYPES) - {interface.ENABLED}) | set(
        interface.TOPIC_TYPES.values())
    defined = {'NS_PER_S': [], 'QoSProfile(': []}
    found = {}
    for name, tree in _modules():
        for node in _constants(tree):
            value = node.value
            if isinstance(value, str) and value in topic_words:
                found.setdefault('topic', set()).add(name)
            if isinstance(value, str) and value in set(COMPRESSIONS) - {'none'}:
                found.setdefault('compression', set()).add(name)
            if type(value) is int and value == 1_000_000_000:  # (1e9 also scales m to nm)
                found.setdefault('ns per s', set()).add(name)
        for node in ast.walk(tree):
            if isinstance(node, ast.Assign) and any(
                    getattr(t, 'id', None) == 'NS_PER_S' for t in node.targets):
                defined['NS_PER_S'].append(name)
            if isinstance(node, ast.Call) and 'QoSProfile' in (
                    getattr(node.func, 'id', None), getattr(node.func, 'attr', None)):
                defined['QoSProfile('].append(name)
    assert defined['NS_PER_S'] == ['timebase.py']
    assert found['ns per s'] == {'timebase.py'}
    assert found['topic'] == {'interface.py'}
    assert found['compression'] == {'core/config/recorder.py'}
    # the nodes' QoS profiles are built in nodes/qos.py; the recorder builds its subscription
    # from the publishers' offers
    assert set(defined['QoSProfile(']) == {'nodes/qos.py', 'nodes/recorder/node.py'}
