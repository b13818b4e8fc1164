"""Shared test settings.

Hypothesis runs without a deadline: the first call of a numba function in a process loads it
from the cache (or compiles it), which takes far longer than any later call.
"""
import json
from pathlib import Path

import pytest
from hypothesis import settings
from scenes import (
    RIG_PARAMETERS,
    RIG_PROTOCOL,
    STUDY_PARAMETERS,
    STUDY_PROTOCOL,
    config_text,
)

settings.register_profile("vibrosweep", deadline=None, max_examples=100)
settings.load_profile("vibrosweep")

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
REFERENCE_CASES = SHARED / "reference" / "cases.json"


@pytest.fixture(scope="session")
def reference_cases():
    """The converged reference values in ../shared/reference/cases.json."""
    if not REFERENCE_CASES.exists():
        pytest.skip(f"{REFERENCE_CASES} not found (the shared folder sits beside the repository)")
    return {c["name"]: c for c in json.loads(REFERENCE_CASES.read_text())["cases"]}


@pytest.fixture
def study_config():
    """A function (grid, **parameter overrides) -> a dimensionless config dict on the study
    parameters; a parameter that is a grid axis is left out of [parameters]."""
    def make(grid, **parameters):
        swept = set(grid) | set(grid.get("points", {}) if isinstance(grid.get("points"), dict)
                                else ())
        params = {k: v for k, v in {**STUDY_PARAMETERS, **parameters}.items() if k not in swept}
        return {"parameters": params, "protocol": dict(STUDY_PROTOCOL), "grid": dict(grid)}
    return make


@pytest.fixture
def short_rig(rig_config):
    """rig_config with a 2 s dwell instead of 60 s: (grid, **parameter overrides) -> dict."""
    def make(grid, **parameters):
        cfg = rig_config(grid, **parameters)
        cfg["protocol"] = {"vibration_on_s": 0.0, "unloading_start_s": 2.0}
        return cfg
    return make


@pytest.fixture
def rig_config():
    """A function (grid, **parameter overrides) -> a physical config dict on the rig preset."""
    def make(grid, **parameters):
        params = {k: v for k, v in {**RIG_PARAMETERS, **parameters}.items() if k not in grid}
        return {"parameters": params, "protocol": dict(RIG_PROTOCOL), "grid": dict(grid)}
    return make


@pytest.fixture
def write_config(tmp_path):
    """A function (config dict, name="config") -> the path of it written as TOML in tmp_path."""
    def write(data, name="config"):
        path = tmp_path / f"{name}.toml"
        path.write_text(config_text(data))
        return path
    return write

@pytest.fixture
def synthetic_ensemble():
    """A function (se=(SE of ln Δγ0, ln v0, α)) -> an Ensemble as ``fit --write-ensemble``
    writes it: Δγ0, v0, α free around the reference rig's values (E*_0 fixed), correlated,
    with a narrow covariance by default and no bootstrap replicates."""
    import numpy as np

    from vibrosweep.ensemble import SCHEMA, SCHEMA_VERSION, ensemble_from_dict

    def make(se=(0.004, 0.01, 0.004)):
        values = {"modulus": 2.8e6, "work_of_adhesion": 0.236, "v0": 44.5e-6, "alpha": 0.531}
        corr = np.array([[1.0, 0.5, -0.2], [0.5, 1.0, -0.6], [-0.2, -0.6, 1.0]])
        cov = corr * np.outer(se, se)
        free = ["work_of_adhesion", "v0", "alpha"]
        return ensemble_from_dict({
            "schema": SCHEMA, "schema_version": SCHEMA_VERSION, "vibrosweep_version": "9.9",
            "campaign": "c.toml", "name": "", "fingerprint": "sha256:" + "ab" * 32,
            "method": "joint",
            "parameters": {n: {"value_si": v, "fixed": n == "modulus"} for n, v in values.items()},
            "covariance": {"parameters": free, "scales": ["log", "log", "linear"],
                           "matrix": cov.tolist()},
            "bootstrap": {"requested": 0, "ok": 0, "seed": 0,
                          "parameters": ["modulus", "work_of_adhesion", "v0", "alpha"],
                          "replicates": []},
            "speed_range_m_per_s": [5e-7, 3e-4]}, "synthetic.json")
    return make


@pytest.fixture
def assert_jacobian_matches_central_differences():
    """A function (t, y, m) asserting that the compiled kernel's analytic Jacobian and ∂f/∂t̃
    at (t̃, y) with the model array m (in the truncated law's mode ``capped``, 0 free or 1
    capped) equal central differences of its rhs (steps 1e-7,
    relative 1e-5: the differences' truncation and rounding are ~1e-7 there); returns the
    Jacobian."""
    import numpy as np

    from vibrosweep import kernel as K

    def check(t, y, m, capped=0):
        jac, dfdt = np.empty((3, 3)), np.empty(3)
        K.jacobian(t, y, m, jac, dfdt, capped)
        fd = np.empty((3, 3))
        for c in range(3):
            h = 1e-7 * max(1.0, abs(y[c]))
            yp, ym = y.copy(), y.copy()
            yp[c] += h
            ym[c] -= h
            fp, fm = np.empty(5), np.empty(5)
            assert K.rhs(t, yp, m, fp, capped) and K.rhs(t, ym, m, fm, capped)
            fd[:, c] = (fp[:3] - fm[:3]) / (2 * h)
        np.testing.assert_allclose(jac, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
        fp, fm = np.empty(5), np.empty(5)
        K.rhs(t + 1e-7, y, m, fp, capped)
        K.rhs(t - 1e-7, y, m, fm, capped)
        np.testing.assert_allclose(dfdt, (fp[:3] - fm[:3]) / 2e-7, rtol=1e-5,
                                   atol=1e-6 * np.abs(fp[:3]).max())
        return jac
    return check


@pytest.fixture
def run_twin():
    """A function (script, disable_jit, timeout=300) running a Python ``script`` in a fresh
    interpreter, with numba's JIT on, or off (``NUMBA_DISABLE_JIT=1``: the kernel then runs
    as the plain-Python twin the compiled code is compared with), and returning the JSON its
    last line of stdout printed."""
    import os
    import subprocess
    import sys

    def run(script, disable_jit, timeout=300):
        env = dict(os.environ)
        if disable_jit:
            env["NUMBA_DISABLE_JIT"] = "1"
        proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                              env=env, timeout=timeout, check=False)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return json.loads(proc.stdout)
    return run
