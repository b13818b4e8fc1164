"""The per-point variable table (vibrosweep.output.POINT_VARIABLES) against what is written and
what the README documents."""
import re
from pathlib import Path

from vibrosweep.output import POINT_VARIABLES, point_values, variables_for
from vibrosweep.parameters import REFERENCE_RIG, to_dimensionless
from vibrosweep.solvers import PointResult
from vibrosweep.status import Status

README = Path(__file__).resolve().parents[2] / "README.md"


def test_every_variable_of_the_table_gets_a_value_and_no_other():
    result = PointResult(status=Status.DETACHED, message="detached", pull_off=3.0)
    _, scales = to_dimensionless(REFERENCE_RIG)
    for physical, values in ((False, point_values(result)), (True, point_values(result, scales))):
        assert list(values) == [v.name for v in variables_for(physical)]


def test_the_fallback_count_is_written():
    result = PointResult(status=Status.DETACHED, message="detached", pull_off=3.0,
                         n_stiff_steps=120, n_fallbacks=7)
    values = point_values(result)
    assert values["n_fallbacks"] == 7 and values["n_stiff_steps"] == 120


def test_the_readme_output_table_names_every_variable():
    text = README.read_text()
    table = text[text.index("## The output file"):text.index("## Statuses")]
    documented = set(re.findall(r"`([a-zA-Z_]+)`", table))
    missing = [v.name for v in POINT_VARIABLES if v.name not in documented]
    assert not missing, f"README's output table lacks {missing}"
