"""ament_pep257 over the same paths as test_flake8.py."""

from ament_pep257.main import main
import pytest
from test_flake8 import lint_paths


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    rc = main(argv=lint_paths())
    assert rc == 0, 'Found code style errors / warnings'
