"""Build the package with colcon in a temporary workspace; check the install as ROS sees it."""

import ast
import os
from pathlib import Path
import shutil
import subprocess
import sys
import textwrap

from friction_drive_axis.cli.processes import find_executable
import pytest

PACKAGE = 'friction_drive_axis'
SOURCE = Path(__file__).resolve().parent.parent
# Never copied into the workspace: build products, environments, recordings, git.
IGNORED = ('.git', '.venv', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info',
           'node_modules',
           '.pytest_cache')


def declared_console_scripts() -> dict[str, str]:
    """Read CONSOLE_SCRIPTS from setup.py: executable name -> 'module:function'."""
    tree = ast.parse((SOURCE / 'setup.py').read_text(encoding='utf-8'))
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(
                isinstance(target, ast.Name) and target.id == 'CONSOLE_SCRIPTS'
                for target in node.targets):
            entries = ast.literal_eval(node.value)
            return dict((part.strip() for part in entry.split('=', 1)) for entry in entries)
    raise AssertionError('setup.py has no CONSOLE_SCRIPTS list')


@pytest.fixture(scope='module')
def colcon_install(tmp_path_factory) -> Path:
    """Run `colcon build` on a copy of the source tree; return the package's install prefix."""
    workspace = tmp_path_factory.mktemp('colcon_ws')
    shutil.copytree(SOURCE, workspace / 'src' / PACKAGE,
                    ignore=shutil.ignore_patterns(*IGNORED))
    env = dict(os.environ, COLCON_HOME=str(workspace / 'colcon_home'))
    result = subprocess.run(
        [find_executable('colcon'), 'build', '--base-paths', 'src'], cwd=workspace, env=env,
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        timeout=600)
    assert result.returncode == 0, result.stdout
    return workspace / 'install' / PACKAGE


def test_console_scripts_are_declared_as_module_function():
    for name, target in declared_console_scripts().items():
        assert name and ':' in target, (name, target)


@pytest.mark.slow
def test_every_declared_executable_is_installed(colcon_install):
    lib = colcon_install / 'lib' / PACKAGE
    declared = declared_console_scripts()
    installed = {path.name for path in lib.iterdir()} if lib.is_dir() else set()
    assert installed == set(declared)
    for name in declared:
        path = lib / name
        assert path.is_file() and os.access(path, os.X_OK), path
        assert path.read_text(encoding='utf-8').startswith('#!'), path


@pytest.mark.slow
def test_ament_marker_package_xml_and_config_are_installed(colcon_install):
    assert (colcon_install / 'share' / 'ament_index' / 'resource_index' / 'packages'
            / PACKAGE).is_file()
    share = colcon_install / 'share' / PACKAGE
    assert (share / 'package.xml').read_bytes() == (SOURCE / 'package.xml').read_bytes()
    config = {path.name for path in (SOURCE / 'config').iterdir() if path.is_file()}
    assert 'fastdds_loopback.xml' in config
    assert {path.name for path in (share / 'config').iterdir()} == config
    assert (share / 'launch' / 'axis.launch.py').read_bytes() == (
        SOURCE / 'launch' / 'axis.launch.py').read_bytes()


@pytest.mark.slow
def test_installed_package_finds_its_share_through_ament_index(colcon_install):
    site_packages = next(colcon_install.glob('lib/python3*/site-packages'))
    code = textwrap.dedent(f"""
        import importlib
        import friction_drive_axis
        from friction_drive_axis import share
        for target in {sorted(declared_console_scripts().values())!r}:
            module, function = target.split(':')
            getattr(importlib.import_module(module), function)
        print(friction_drive_axis.__file__)
        print(share.share_dir())
        print(share.loopback_profile_path())
        from friction_drive_axis.cli.processes import find_executable
        print(find_executable('driver'))  # what bringup starts: the installed sibling
    """)
    env = dict(os.environ, PYTHONPATH=str(site_packages), AMENT_PREFIX_PATH=str(colcon_install))
    # cwd: python -c puts the working directory first on sys.path.
    result = subprocess.run([sys.executable, '-c', code], env=env, cwd=colcon_install,
                            stdin=subprocess.DEVNULL,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    module_file, share_dir, profile, driver = map(Path, result.stdout.split())
    assert module_file.is_relative_to(site_packages)  # the installed copy, not the source tree
    assert share_dir == colcon_install / 'share' / PACKAGE
    assert profile == share_dir / 'config' / 'fastdds_loopback.xml'
    assert driver == colcon_install / 'lib' / PACKAGE / 'driver'
