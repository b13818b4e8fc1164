"""Tests of vibrosweep.ensemble without a fit: the fit file's schema (round trips, every bad
file as one line), and the draws against the numbers they come from — the stored mean and
covariance (within the standard error of 20000 draws), the truncated normal for α near 1,
and membership of the stored bootstrap replicates.

The fit -> file -> draws chain on synthetic campaigns is in tests/integration/test_fit_cli.py.
"""
from __future__ import annotations

import copy
import dataclasses
import json
import math

import numpy as np
import pytest
from scipy import stats

from vibrosweep.config import ConfigError
from vibrosweep.ensemble import (BATCH, PARAMETERS, SCHEMA, SCHEMA_VERSION, EnsembleError, draw,
                                 ensemble_from_dict, ensemble_json, ensemble_to_dict,
                                 from_fitted_scale, load_ensemble, to_fitted_scale,
                                 write_ensemble)

VALUES = {"modulus": 2.8e6, "work_of_adhesion": 0.236, "v0": 44.5e-6, "alpha": 0.531}
#: standard errors on the fitted scales (ln, ln, ln, linear) and correlations
SE = np.array([0.01, 0.02, 0.08, 0.03])
CORR = np.array([[1.0, 0.3, 0.1, 0.0],
                 [0.3, 1.0, 0.6, -0.2],
                 [0.1, 0.6, 1.0, -0.7],
                 [0.0, -0.2, -0.7, 1.0]])
COV = CORR * np.outer(SE, SE)


def replicates(n=30, seed=5, values=VALUES):
    rng = np.random.default_rng(seed)
    theta = rng.multivariate_normal([to_fitted_scale(k, values[k]) for k in PARAMETERS], COV, n)
    return np.column_stack([from_fitted_scale(k, theta[:, i])
                            for i, k in enumerate(PARAMETERS)])


def document(values=VALUES, cov=COV, reps=None, fixed=(), requested=None):
    """A minimal fit file with the given numbers (SI)."""
    reps = replicates() if reps is None else np.asarray(reps)
    free = [n for n in PARAMETERS if n not in fixed]
    keep = [PARAMETERS.index(n) for n in free]
    cov = np.asarray(cov)[np.ix_(keep, keep)] if np.asarray(cov).shape[0] == 4 else cov
    return {
        "schema": SCHEMA, "schema_version": SCHEMA_VERSION, "vibrosweep_version": "9.9",
        "campaign": "c.toml", "name": "sphere B",
        "fingerprint": "sha256:" + "ab" * 32, "method": "joint",
        "parameters": {n: {"value_si": values[n], "fixed": n in fixed} for n in PARAMETERS},
        "covariance": {"parameters": free, "scales": ["linear" if n == "alpha" else "log"
                                                      for n in free],
                       "matrix": np.asarray(cov).tolist()},
        "bootstrap": {"requested": len(reps) if requested is None else requested,
                      "ok": len(reps), "seed": 0, "parameters": list(PARAMETERS),
                      "replicates": reps.tolist()},
        "speed_range_m_per_s": [5e-7, 3e-4],
    }


def same(a, b):
    """Two ensembles hold the same numbers and labels (``source`` aside)."""
    for f in dataclasses.fields(a):
        if f.name == "source":
            continue
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray):
            assert x.shape == y.shape and np.array_equal(x, y), f.name
        elif f.name == "values":
            assert dict(x) == dict(y)
        else:
            assert x == y, f.name


# ------------------------------------------------------------------------- the file
def test_the_document_round_trips_through_the_dataclass_and_a_file(tmp_path):
    doc = document()
    ens = ensemble_from_dict(doc, "doc")
    assert dict(ens.values) == VALUES and ens.free == PARAMETERS and ens.fixed == ()
    assert np.array_equal(ens.covariance, COV) and np.array_equal(ens.replicates,
                                                                 replicates())
    assert ens.bootstrap_ok == 30 and ens.speed_range == (5e-7, 3e-4)
    again = ensemble_to_dict(ens)
    same(ensemble_from_dict(again), ens)
    path = write_ensemble(tmp_path / "fit.json", ens)
    loaded = load_ensemble(path)
    same(loaded, ens)
    assert loaded.source == str(path)
    # floats survive the text exactly, and the written text is the document's
    assert json.loads(path.read_text()) == json.loads(ensemble_json(again))
    assert ensemble_to_dict(loaded) == again
    # the values in the run config's units beside SI
    p = again["parameters"]
    assert p["v0"]["value"] == pytest.approx(44.5) and p["v0"]["unit"] == "um/s"
    assert p["modulus"]["value"] == pytest.approx(2.8) and p["modulus"]["run_config_key"] is None
    assert p["alpha"]["fitted_scale"] == "linear" and p["v0"]["fitted_scale"] == "log"


def test_the_ensemble_is_frozen():
    ens = ensemble_from_dict(document())
    with pytest.raises(dataclasses.FrozenInstanceError):
        ens.name = "x"
    with pytest.raises(TypeError):
        ens.values["v0"] = 1.0
    with pytest.raises(ValueError):
        ens.covariance[0, 0] = 1.0
    with pytest.raises(ValueError):
        ens.replicates[0, 0] = 1.0


def _edit(path, value):
    def edit(doc):
        *head, last = path
        table = doc
        for k in head:
            table = table[k]
        if value is KeyError:
            del table[last]
        else:
            table[last] = value(table[last]) if callable(value) else value
    return edit


@pytest.mark.parametrize("edit, message", [
    (_edit(["covariance", "matrix"], KeyError), "missing key 'covariance.matrix'"),
    (_edit(["bootstrap"], KeyError), "missing key 'bootstrap'"),
    (_edit(["parameters", "v0", "value_si"], KeyError), "missing key 'parameters.v0.value_si'"),
    (_edit(["schema_version"], 2), "schema_version: 2 (written by vibrosweep 9.9): this "
                                   "vibrosweep"),
    (_edit(["schema_version"], KeyError), "missing key 'schema_version'"),
    (_edit(["schema"], "vibrosweep-run"), "schema: \"vibrosweep-run\": not a vibrosweep fit file"),
    (_edit(["fingerprint"], "abc"), "fingerprint: \"abc\": must be 'sha256:'"),
    (_edit(["parameters", "alpha", "value_si"], -0.5), "parameters.alpha.value_si: -0.5: must "
                                                       "be > 0"),
    (_edit(["parameters", "v0", "value_si"], "44.5"), "parameters.v0.value_si: \"44.5\" is not "
                                                      "a finite number"),
    (_edit(["parameters", "modulus", "fixed"], True), "covariance.parameters: [\"modulus\", "
                                                      "\"work_of_adhesion\", \"v0\", \"alpha\"]: "
                                                      "must be [\"work_of_adhesion\""),
    (_edit(["covariance", "scales"], ["log"] * 4), "covariance.scales"),
    (_edit(["covariance", "matrix"], lambda m: m[:3]), "covariance.matrix: must be an array of "
                                                       "4 rows of 4 numbers"),
    (_edit(["covariance", "matrix"], lambda m: [r[:] for r in m[:3]] + [[0, 0, 1, 0]]),
     "covariance.matrix: is not symmetric"),
    (_edit(["covariance", "matrix"], (-np.eye(4)).tolist()), "not positive semi-definite"),
    (_edit(["bootstrap", "replicates"], lambda r: r[:-1]), "bootstrap.replicates: 29 rows, but "
                                                           "bootstrap.ok = 30"),
    (_edit(["bootstrap", "replicates"], lambda r: r[:5] + [r[5][:3]] + r[6:]),
     "bootstrap.replicates[5]: "),
    (_edit(["bootstrap", "ok"], True), "bootstrap.ok: true: must be an integer >= 0"),
    (_edit(["bootstrap", "parameters"], ["E", "g", "v", "a"]), "bootstrap.parameters"),
    (_edit(["speed_range_m_per_s"], [3e-4, 5e-7]), "speed_range_m_per_s: [0.0003, 5e-07]: "
                                                   "high < low"),
])
def test_bad_documents_are_one_line_naming_the_file_and_the_key(tmp_path, edit, message):
    doc = copy.deepcopy(document())
    edit(doc)
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(EnsembleError) as info:
        load_ensemble(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and "\n" not in text
    assert message in text
    assert isinstance(info.value, ConfigError)  # exit code 2 wherever the CLI meets it


def test_bad_files_are_one_line(tmp_path):
    cases = {"missing.json": None, "text.json": "{\"schema\": \n", "list.json": "[1, 2]",
             "bin.json": b"\xff\xfe\x00"}
    messages = {"missing.json": "cannot read the fit file: No such file",
                "text.json": "not JSON: line 2, column 1",
                "list.json": "the top level must be a JSON object, not an array",
                "bin.json": "not UTF-8 text"}
    for name, content in cases.items():
        path = tmp_path / name
        if isinstance(content, bytes):
            path.write_bytes(content)
        elif content is not None:
            path.write_text(content)
        with pytest.raises(EnsembleError) as info:
            load_ensemble(path)
        text = str(info.value)
        assert text.startswith(f"{path}: ") and "\n" not in text, text
        assert messages[name] in text, text


def test_write_refuses_an_existing_file_and_a_document_it_could_not_read(tmp_path):
    path = tmp_path / "fit.json"
    path.write_text("keep")
    with pytest.raises(EnsembleError, match="exists: overwrite it explicitly"):
        write_ensemble(path, document())
    assert path.read_text() == "keep"
    write_ensemble(path, document(), overwrite=True)
    assert load_ensemble(path).name == "sphere B"
    bad = document()
    del bad["fingerprint"]
    with pytest.raises(EnsembleError, match="missing key 'fingerprint'"):
        write_ensemble(tmp_path / "new.json", bad)
    assert not (tmp_path / "new.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.json"]  # no temporary left


# ------------------------------------------------------------------------- covariance draws
def test_covariance_draws_have_the_stored_mean_and_covariance():
    """20000 draws mapped to the fitted scales: each mean within 4 standard errors
    (sqrt(Σii/n)) of the fitted value, each covariance entry within 4 standard errors of the
    stored one (the normal's Var(S_ij) = (Σii Σjj + Σij²)/(n − 1))."""
    n = 20000
    ens = ensemble_from_dict(document())
    d = draw(ens, n, seed=11, draw="covariance")
    assert len(d) == n and d.replicate is None and d.rejected == 0  # α ≤ 1 is 15 sd away
    theta = np.column_stack([to_fitted_scale(k, d[k]) for k in PARAMETERS])
    mean = np.array([to_fitted_scale(k, VALUES[k]) for k in PARAMETERS])
    se_mean = np.sqrt(np.diag(COV) / n)
    assert np.all(np.abs(theta.mean(axis=0) - mean) < 4 * se_mean), (theta.mean(0) - mean) / se_mean
    sample = np.cov(theta, rowvar=False)
    se_cov = np.sqrt((np.outer(np.diag(COV), np.diag(COV)) + COV ** 2) / (n - 1))
    z = (sample - COV) / se_cov
    assert np.all(np.abs(z) < 4), z
    for k in ("modulus", "work_of_adhesion", "v0"):
        assert np.all(d[k] > 0)


def test_alpha_beyond_one_is_rejected_and_the_rest_is_the_truncated_normal():
    """α = 0.97 ± 0.05: P(α > 1) = 1 − Φ(0.6) = 0.274 of the normal draws are redrawn; the
    kept α follow the normal truncated at 1, whose mean and sd scipy.stats.truncnorm gives."""
    values = dict(VALUES, alpha=0.97)
    cov = np.diag([1e-4, 1e-4, 1e-4, 0.05 ** 2])
    ens = ensemble_from_dict(document(values=values, cov=cov))
    n = 20000
    d = draw(ens, n, seed=3, draw="covariance")
    a = d["alpha"]
    assert a.max() <= 1.0 and a.min() > 0
    made = n + d.rejected
    p = stats.norm.sf(0.6)
    assert abs(d.rejected / made - p) < 4 * math.sqrt(p * (1 - p) / made)
    tn = stats.truncnorm(-np.inf, (1.0 - 0.97) / 0.05, loc=0.97, scale=0.05)
    assert abs(a.mean() - tn.mean()) < 4 * tn.std() / math.sqrt(n)
    assert a.std() == pytest.approx(tn.std(), rel=0.05)


def test_covariance_draws_are_reproducible_and_do_not_depend_on_the_count():
    ens = ensemble_from_dict(document())
    a = draw(ens, 3000, seed=4, draw="covariance").as_array()
    b = draw(ens, 3000, seed=4, draw="covariance").as_array()
    c = draw(ens, 100, seed=4, draw="covariance").as_array()
    assert np.array_equal(a, b) and np.array_equal(a[:100], c)
    assert 3000 > BATCH  # the prefix property holds across batches
    assert not np.array_equal(a, draw(ens, 3000, seed=5, draw="covariance").as_array())


def test_fixed_parameters_keep_their_value():
    ens = ensemble_from_dict(document(fixed=("modulus", "work_of_adhesion")))
    assert ens.free == ("v0", "alpha") and ens.covariance.shape == (2, 2)
    d = draw(ens, 500, seed=0, draw="covariance")
    assert np.all(d["modulus"] == VALUES["modulus"])
    assert np.all(d["work_of_adhesion"] == VALUES["work_of_adhesion"])
    assert np.std(np.log(d["v0"])) == pytest.approx(SE[2], rel=0.15)
    none_free = ensemble_from_dict(document(fixed=PARAMETERS, cov=np.zeros((0, 0))))
    assert np.all(draw(none_free, 3, draw="covariance").as_array() ==
                  np.array([VALUES[k] for k in PARAMETERS]))


def test_an_alpha_far_beyond_one_gives_up_in_one_line():
    ens = ensemble_from_dict(document(values=dict(VALUES, alpha=1.4),
                                      cov=np.diag([1e-4, 1e-4, 1e-4, 0.01 ** 2])))
    with pytest.raises(EnsembleError, match=r"covariance: only 0 of \d+ draws have "
                                            r"0 < alpha <= 1 \(fitted alpha = 1.4\)"):
        draw(ens, 10, draw="covariance")


# ------------------------------------------------------------------------- bootstrap draws
def test_bootstrap_draws_are_stored_replicates():
    reps = replicates(12)
    ens = ensemble_from_dict(document(reps=reps))
    few = draw(ens, 12, seed=1, draw="bootstrap")
    assert sorted(few.replicate.tolist()) == list(range(12))  # each once, without replacement
    assert np.array_equal(few.as_array(), reps[few.replicate])
    many = draw(ens, 1000, seed=1, draw="bootstrap")
    rows = {tuple(r) for r in reps}
    assert all(tuple(r) in rows for r in many.as_array())  # members, compared value by value
    assert set(many.replicate.tolist()) == set(range(12))  # with replacement: all appear
    assert np.array_equal(many.as_array(), draw(ens, 1000, seed=1).as_array())  # the default
    assert not np.array_equal(many.replicate, draw(ens, 1000, seed=2).replicate)
    assert many.parameter_sets()[7] == dict(zip(PARAMETERS, reps[many.replicate[7]]))


def test_bootstrap_replicates_the_run_model_refuses_are_not_drawn():
    reps = replicates(6)
    reps[2, 3] = 1.2  # α > 1: the fit allows up to 1.5, the run model up to 1
    ens = ensemble_from_dict(document(reps=reps))
    d = draw(ens, 500, seed=0)
    assert 2 not in d.replicate and set(d.replicate.tolist()) == {0, 1, 3, 4, 5}


def test_no_replicates_is_one_line_pointing_at_the_alternatives():
    ens = ensemble_from_dict(document(reps=np.zeros((0, 4)), requested=0), "fit.json")
    with pytest.raises(EnsembleError) as info:
        draw(ens, 4, draw="bootstrap")
    text = str(info.value)
    assert text.startswith("fit.json: bootstrap.replicates: no replicates") and "\n" not in text
    assert "--bootstrap N" in text and "covariance" in text
    assert len(draw(ens, 4, draw="covariance")) == 4


@pytest.mark.parametrize("kwargs, message", [
    ({"samples": 0}, "samples = 0: must be an integer >= 1"),
    ({"samples": 2.5}, "samples = 2.5"),
    ({"samples": 3, "seed": -1}, "seed = -1"),
    ({"samples": 3, "draw": "normal"}, "draw = 'normal': must be one of 'bootstrap', "
                                       "'covariance'"),
])
def test_bad_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        draw(ensemble_from_dict(document()), **kwargs)
