"""Build the package with colcon in a temporary workspace; check the install as ROS sees it."""

import ast
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
import textwrap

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


#: the marker before the README's command block for colcon inside the venv
README_MARKER = '<!-- colcon-venv: run by test/test_colcon_build.py -->'


def readme_colcon_lines() -> list[str]:
    """Return the lines of the README's "colcon inside this repository's .venv" block."""
    text = (SOURCE / 'README.md').read_text(encoding='utf-8')
    assert README_MARKER in text, 'the README lost its colcon-venv block'
    block = text.split(README_MARKER, 1)[1].lstrip()
    assert block.startswith('```bash\n'), block[:40]
    return block[len('```bash\n'):].split('```', 1)[0].strip().splitlines()


def run_readme_lines(repository: Path, lines: list[str]) -> subprocess.CompletedProcess:
    """
    Run README lines with bash in a copy of the repository whose .venv is this suite's.

    ``make venv`` is left out (it is what built the venv this suite runs in, and in a copy with
    a borrowed .venv it could reinstall the copy into it); every other line runs as written.
    """
    script = ['set -eo pipefail']  # (not -u: colcon's setup.bash reads unset variables)
    for line in lines:
        script.append(line.replace('make venv && ', '', 1))
    env = {k: v for k, v in os.environ.items() if not k.startswith(('COLCON', 'AMENT', 'VIRTUAL'))}
    env.update(COLCON_HOME=str(repository / '.colcon_home'), PATH=os.defpath)
    return subprocess.run(['bash', '-c', '\n'.join(script)], cwd=repository, env=env,
                          stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, text=True, timeout=600)


@pytest.fixture(scope='module')
def readme_repository(tmp_path_factory) -> Path:
    """Return a copy of the source tree (a fresh clone, as the README starts from)."""
    repository = tmp_path_factory.mktemp('colcon') / PACKAGE
    shutil.copytree(SOURCE, repository, ignore=shutil.ignore_patterns(*IGNORED))
    (repository / '.venv').symlink_to(Path(sys.prefix))
    return repository


@pytest.fixture(scope='module')
def colcon_install(readme_repository) -> Path:
    """Build with the README's lines (activate, colcon build, source, an installed script)."""
    lines = [line for line in readme_colcon_lines() if not line.startswith('colcon test')]
    assert any(line.startswith('colcon build --packages-select') for line in lines), lines
    result = run_readme_lines(readme_repository, lines)
    assert result.returncode == 0, result.stdout[-4000:]
    assert ' resolved' in result.stdout, result.stdout[-4000:]  # the installed simulate ran
    return readme_repository / 'install' / PACKAGE


@pytest.mark.slow
def test_the_readme_colcon_test_line_runs_the_tests_and_reports_them(readme_repository,
                                                                     colcon_install):
    [line] = [line for line in readme_colcon_lines() if line.startswith('colcon test')]
    assert ' --packages-select friction_drive_axis ' in line
    assert line.endswith('&& colcon test-result --all --verbose')
    # one quick test selected (the suite runs on its own); the rest of the line as written
    selected = line.replace('colcon test --packages-select friction_drive_axis',
                            'colcon test --packages-select friction_drive_axis --pytest-args -k '
                            'test_console_scripts_are_declared_as_module_function', 1)
    lines = [line for line in readme_colcon_lines() if not line.startswith(('colcon', 'install/'))]
    result = run_readme_lines(readme_repository, lines + [selected])
    assert result.returncode == 0, result.stdout[-4000:]
    assert re.search(r'Summary: 1 tests?, 0 errors, 0 failures, 0 skipped', result.stdout), \
        result.stdout[-4000:]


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
