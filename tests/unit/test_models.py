"""vibrosweep.models: the model table a run is built from."""
import pytest

from vibrosweep.models import MODEL_KINDS, model_specs
from vibrosweep.options import ModelOptions, StudyOptions
from vibrosweep.output import variables_for


def test_every_kind_has_a_status_variable_and_the_full_model_the_output_table():
    specs = model_specs(ModelOptions(MODEL_KINDS), StudyOptions(), physical=True)
    assert [s.name for s in specs] == list(MODEL_KINDS)
    for spec in specs:
        assert "status" in [v.name for v in spec.variables]
    assert specs[0].variables == variables_for(True)
    # which models copy amplitude-0 points across frequencies and which need numba
    assert {s.name: (s.shares_zero_amplitude, s.needs_kernel) for s in specs} == {
        "full": (True, True), "high_frequency": (True, False), "shui2020": (True, False),
        "linear": (False, False)}


def test_the_preload_study_is_one_model():
    [spec] = model_specs(ModelOptions(), StudyOptions(kind="preload"), physical=False)
    assert spec.name == "preload" and not spec.shares_zero_amplitude


@pytest.mark.parametrize("kind", ["fulll", ["full", "full"], []])
def test_bad_model_lists_are_refused(kind):
    with pytest.raises(ValueError):
        ModelOptions(kind)
