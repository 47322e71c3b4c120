"""doc/parameters.md is generated from the schema: it must be current."""

from pathlib import Path

from friction_drive_axis.cli.parameter_tables import render
from friction_drive_axis.core.config.controller import ControllerConfig
from friction_drive_axis.core.config.schema import leaves, markdown_table

DOC = Path(__file__).resolve().parent.parent / 'doc' / 'parameters.md'


def test_shipped_parameter_document_is_current():
    assert DOC.read_text(encoding='utf-8') == render(), (
        'doc/parameters.md is stale: python -m friction_drive_axis.cli.parameter_tables '
        '> doc/parameters.md')


def test_every_leaf_has_a_row_with_its_default_and_range():
    table = markdown_table(ControllerConfig)
    for leaf in leaves(ControllerConfig):
        assert f'| `{leaf.name}` |' in table
    assert '| `imc.cutoff_hz` | 300 | Hz | 0.1 … 100000 |' in table
    assert '| `pid.anti_windup` | `back_calculation` |  | none \\| clamping \\| back_calculation' \
        in table
