"""ament_flake8 over the package, the tests, the benches and setup.py, as `colcon test` runs it."""

from pathlib import Path

from ament_flake8.main import main_with_errors
import pytest

ROOT = Path(__file__).resolve().parent.parent


def lint_paths() -> list[str]:
    """Return what the linters check: never .venv, build/, install/ or runs/."""
    candidates = ('friction_drive_axis', 'test', 'bench', 'launch', 'setup.py')
    return [str(ROOT / name) for name in candidates if (ROOT / name).exists()]


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    rc, errors = main_with_errors(argv=lint_paths())
    assert rc == 0, f'Found {len(errors)} code style errors / warnings:\n' + '\n'.join(errors)
