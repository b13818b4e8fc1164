"""The per-point variable table (vibrosweep.output.POINT_VARIABLES) against what is written and
what docs/output.md documents."""
import re

import pytest
from pathlib import Path

from vibrosweep.output import POINT_VARIABLES, point_values, variables_for
from vibrosweep.parameters import REFERENCE_RIG, to_dimensionless
from vibrosweep.solvers import PointResult
from vibrosweep.status import Status

OUTPUT_DOC = Path(__file__).resolve().parents[2] / "docs" / "output.md"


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


def test_the_output_docs_table_names_every_variable():
    text = OUTPUT_DOC.read_text()
    table = text[text.index("### Variables"):text.index("### Attributes")]
    documented = set(re.findall(r"`([a-zA-Z_]+)`", table))
    missing = [v.name for v in POINT_VARIABLES if v.name not in documented]
    assert not missing, f"docs/output.md's variable table lacks {missing}"


def test_physical_messages_say_seconds_and_millinewtons():
    from vibrosweep.output import physical_message
    from vibrosweep.parameters import REFERENCE_RIG, reference_scales
    scales = reference_scales(REFERENCE_RIG)
    text = physical_message("detached at t = 66727.1; ill-conditioned: pull-off 18.5 at "
                            "rtol/10", scales)
    seconds = 66727.1 / REFERENCE_RIG.natural_frequency
    assert f"t = {seconds:.6g} s (66727.1 in units of 1/omega_n)" in text
    assert f"pull-off {18.5 * scales.force * 1e3:.6g} mN (18.5 in units of F_r)" in text
    assert physical_message("contact lost at t = 0.230239, before", None) == (
        "contact lost at t = 0.230239, before")


def test_skipping_stop_codes_follow_the_envelope_method_s_phases():
    from vibrosweep.output import SKIPPING_STOP_CODES
    from vibrosweep.solvers.envelope import SKIPPING_STOPS
    assert list(SKIPPING_STOP_CODES) == list(SKIPPING_STOPS)
    assert sorted(SKIPPING_STOP_CODES.values()) == list(range(1, len(SKIPPING_STOPS) + 1))


def test_the_mean_stress_at_pull_off_is_force_over_area_in_both_unit_systems():
    """Against the JKR pull-off under load control (a^3 = 3/2 at F = 3/2, docs/model.md §3)
    and the rig's scales computed by hand: 1.5 pi R dgamma0 over pi a^2."""
    import math
    a = 1.5 ** (1 / 3)
    result = PointResult(status=Status.DETACHED, message="", pull_off=1.5, abar_at_pull_off=a)
    _, scales = to_dimensionless(REFERENCE_RIG)
    values = point_values(result, scales)
    assert values["mean_stress_at_pull_off"] == pytest.approx(1.5 / (math.pi * a * a), rel=1e-15)
    rig = REFERENCE_RIG
    a_r = (3 * math.pi * rig.work_of_adhesion * rig.radius ** 2 / (4 * rig.modulus)) ** (1 / 3)
    force = 1.5 * math.pi * rig.radius * rig.work_of_adhesion  # N
    stress = force / (math.pi * (a * a_r) ** 2) / 1e6  # MPa
    assert values["mean_stress_at_pull_off_MPa"] == pytest.approx(stress, rel=1e-12)
    missing = point_values(PointResult(status=Status.TIME_LIMIT, message=""), scales)
    assert math.isnan(missing["mean_stress_at_pull_off"])
