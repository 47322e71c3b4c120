"""
The launch file and bringup start the same nodes, from one table (``interface.NODES``).

There is no launch/launch_ros wheel on PyPI, so where they do not import (here) the launch file
is checked statically: it takes every executable and node name from the table and writes none
of its own. Where ``launch_ros`` imports (an apt-installed Jazzy), the launch description is
evaluated and its Node actions compared with the table.
"""

import ast
import importlib.util
from pathlib import Path

from friction_drive_axis import interface
from friction_drive_axis.cli import bringup, launcher
import pytest

ROOT = Path(__file__).resolve().parent.parent
LAUNCH_FILE = ROOT / 'launch' / 'axis.launch.py'


def console_scripts() -> dict:
    tree = ast.parse((ROOT / 'setup.py').read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and getattr(node.targets[0], 'id', '') == \
                'CONSOLE_SCRIPTS':
            return dict(e.split(' = ') for e in ast.literal_eval(node.value))
    raise AssertionError('no CONSOLE_SCRIPTS in setup.py')


def test_the_node_table_names_real_executables_and_the_interface_node_names():
    scripts = console_scripts()
    assert [n.node for n in interface.NODES] == [interface.DRIVER_NODE, interface.CONTROLLER_NODE,
                                                 interface.SEQUENCER_NODE, interface.RECORDER_NODE]
    for entry in interface.NODES:
        assert entry.executable in scripts, entry
    args = bringup.build_parser().parse_args([])
    assert launcher.node_list(args) == [(n.label, n.executable) for n in interface.NODES]
    args = bringup.build_parser().parse_args(['--no-sequencer', '--no-record'])
    assert launcher.node_list(args) == [('driver', 'driver'), ('controller', 'controller')]


def test_the_launch_file_takes_its_nodes_from_the_table():
    tree = ast.parse(LAUNCH_FILE.read_text(encoding='utf-8'))
    imported = {(n.module, a.name) for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)
                for a in n.names}
    assert ('friction_drive_axis.interface', 'NODES') in imported
    assert any(isinstance(n, ast.FunctionDef) and n.name == 'generate_launch_description'
               for n in tree.body)
    names = {s for e in interface.NODES for s in (e.executable, e.node)}
    literals = {n.value for n in ast.walk(tree)
                if isinstance(n, ast.Constant) and isinstance(n.value, str)}
    assert not names & literals, names & literals  # no executable or node name of its own
    assert {'params_file', 'namespace', 'nodes', 'use_sim_time'} <= literals


@pytest.mark.skipif(importlib.util.find_spec('launch_ros') is None,
                    reason='launch_ros is not installed (no PyPI wheel; apt on a Jazzy machine)')
def test_the_launch_description_evaluates_to_the_table():  # pragma: no cover - needs launch_ros
    from launch import LaunchContext
    spec = importlib.util.spec_from_file_location('axis_launch', LAUNCH_FILE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    description = module.generate_launch_description()
    context = LaunchContext()
    for action in description.entities:
        action.visit(context)
    nodes = module._nodes(context)
    assert [n.node_executable for n in nodes] == [e.executable for e in interface.NODES]
