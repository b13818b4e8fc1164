"""The compiled Floquet multipliers (kernel.eigenvalues3, kernel.multipliers) against
numpy's LAPACK eigenvalues and against eigenvalues known by construction."""
import math

import numpy as np
import pytest

from vibrosweep import kernel as K


def _ours(mat):
    re, im = np.empty(3), np.empty(3)
    assert K.eigenvalues3(np.ascontiguousarray(mat, dtype=float), re, im)
    return re + 1j * im


def _distance(a, b):
    """The largest distance from an eigenvalue of one set to the nearest of the other."""
    return max(max(min(abs(x - y) for y in b) for x in a),
               max(min(abs(x - y) for y in a) for x in b))


def _separation(values):
    return min(abs(values[i] - values[j]) for i in range(3) for j in range(i + 1, 3))


def _known(rng, kind):
    """A matrix S B S⁻¹ with B's eigenvalues known: real ones, a complex pair and a real one
    (ringing), or a triangular matrix (its diagonal). Returns (matrix, eigenvalues)."""
    if kind == "real":
        values = rng.uniform(-1.0, 1.0, 3).astype(complex)
        block = np.diag(values.real)
    elif kind == "pair":
        r, angle, third = rng.uniform(0.0, 1.0), rng.uniform(0.01, np.pi - 0.01), rng.uniform(-1, 1)
        c, s = r * math.cos(angle), r * math.sin(angle)
        block = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, third]])
        values = np.array([complex(c, s), complex(c, -s), third])
    else:
        block = np.triu(rng.standard_normal((3, 3)))
        values = np.diag(block).astype(complex)
        return block, values
    similarity = rng.standard_normal((3, 3))
    return similarity @ block @ np.linalg.inv(similarity), values


@pytest.mark.parametrize("kind", ["real", "pair", "triangular"])
def test_eigenvalues_are_those_known_by_construction(kind):
    """Eigenvalues separated by more than 1e-2 of the matrix's scale (similarities of
    condition ≤ 1e8) are found to within 1e-12 of it (numpy's own error on such matrices: up
    to ~4e-13)."""
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(3000):
        mat, values = _known(rng, kind)
        scale = np.abs(mat).max()
        if _separation(values) < 1e-2 * scale or np.linalg.cond(mat) > 1e8:
            continue
        checked += 1
        assert _distance(_ours(mat), values) <= 1e-12 * scale, (mat, values)
    assert checked > 1000


def test_eigenvalues_match_numpy_on_random_matrices_of_any_scale():
    rng = np.random.default_rng(11)
    for _ in range(3000):
        mat = rng.standard_normal((3, 3)) * 10.0 ** rng.uniform(-6, 6)
        numpy_values = np.linalg.eigvals(mat)
        scale = np.abs(mat).max()
        if _separation(numpy_values) < 1e-3 * scale:
            continue
        assert _distance(_ours(mat), numpy_values) <= 1e-12 * scale


def test_a_double_root_is_found_to_sqrt_eps():
    """A Jordan block of μ = 0.9 (two merging real multipliers) under similarities of
    condition ≤ 1e3: both within 1e-5 of 0.9 (a defective double root is determined to
    ~sqrt(eps) times the conditioning only; measured: numpy up to 7.5e-7, these 1.8e-6), the
    simple third one to 1e-10 (measured 2.8e-12)."""
    rng = np.random.default_rng(3)
    block = np.array([[0.9, 1.0, 0.0], [0.0, 0.9, 0.0], [0.0, 0.0, -0.3]])
    for _ in range(200):
        similarity = rng.standard_normal((3, 3))
        if np.linalg.cond(similarity) > 1e3:
            continue
        values = _ours(similarity @ block @ np.linalg.inv(similarity))
        near = sorted(values, key=lambda v: abs(v - 0.9))
        assert abs(near[0] - 0.9) < 1e-5 and abs(near[1] - 0.9) < 1e-5
        assert abs(near[2] + 0.3) < 1e-10


def test_degenerate_and_invalid_matrices():
    re, im = np.empty(3), np.empty(3)
    assert K.eigenvalues3(np.zeros((3, 3)), re, im)
    assert np.all(re == 0.0) and np.all(im == 0.0)
    np.testing.assert_allclose(np.sort(_ours(np.eye(3) * 0.5).real), [0.5] * 3, atol=1e-12)
    bad = np.eye(3)
    bad[1, 2] = math.nan
    assert not K.eigenvalues3(bad, re, im)
    assert all(math.isnan(v) for v in K.multipliers(bad))


def _numpy_multipliers(mono):
    """The envelope method's former NumPy form of the multipliers: the compiled one's reference."""
    top, ring, real = 0.0, 0.0, []
    for mu in np.linalg.eigvals(mono).tolist():
        top = max(top, abs(mu))
        if abs(mu.imag) >= 1e-9 or mu.real < 0:
            ring = max(ring, abs(mu))
        if abs(mu.imag) < 1e-9:
            real.append(mu.real)
    return top, ring, (max(real) if real else -1.0)


@pytest.mark.parametrize("values, expected", [
    ((0.95, 0.3, 0.01), (0.95, 0.0, 0.95)),          # the fold's real multiplier dominates
    ((0.95, -0.6, 0.01), (0.95, 0.6, 0.95)),         # period-2 ringing: a negative multiplier
    ((0.68j, -0.68j, 1e-4), (0.68, 0.68, 1e-4)),     # the dwell's complex pair
])
def test_multipliers_sort_the_eigenvalues_out(values, expected):
    """The three numbers the macro-steps decide on, for matrices with the multipliers of the
    rig's dwell, of a ringing orbit and near the fold (S diag S⁻¹ or the real form of a
    pair)."""
    rng = np.random.default_rng(5)
    similarity = rng.standard_normal((3, 3))
    a, b, c = values
    if isinstance(a, complex):
        block = np.array([[a.real, -a.imag, 0.0], [a.imag, a.real, 0.0], [0.0, 0.0, c]])
    else:
        block = np.diag([a, b, c])
    mono = similarity @ block @ np.linalg.inv(similarity)
    got = K.multipliers(mono)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    np.testing.assert_allclose(got, _numpy_multipliers(mono), atol=1e-12)


def test_multipliers_of_the_period_map_match_numpy():
    """On monodromy matrices of the study scene's dwell and unloading (PeriodMap at states
    along a resolved run), the compiled multipliers are numpy's to 1e-12."""
    from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
    from vibrosweep.solvers.dopri5 import Workspace, run_kernel
    from vibrosweep.solvers.periodic import PeriodMap
    from vibrosweep.solvers.result import HistoryOptions, SolverOptions

    params = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                     preload=-6.547, rate=-1.0)
    protocol, vibration = Protocol(5.0, 20.0), Vibration(8.0, 16.62)
    options = SolverOptions()
    ws = Workspace(params, protocol, vibration, options, HistoryOptions())
    phi = PeriodMap(ws, options)
    compared = 0
    for n in range(3, 63, 3):
        assert run_kernel(ws, options, math.inf, phi.time(n)) is None
        code, _, mono, _, _ = phi(ws.y[:3].copy(), n)
        assert code == K.OP_OK
        np.testing.assert_allclose(K.multipliers(mono), _numpy_multipliers(mono), atol=1e-12)
        compared += 1
    assert compared == 20


TWIN = """
import json, numpy as np
from vibrosweep import kernel as K
rng = np.random.default_rng(1)
out = []
for _ in range(200):
    mat = rng.standard_normal((3, 3))
    re, im = np.empty(3), np.empty(3)
    K.eigenvalues3(mat, re, im)
    out.append(list(re) + list(im) + list(K.multipliers(mat)))
print(json.dumps(out))
"""


def test_compiled_multipliers_match_their_plain_python_twin(run_twin):
    runs = [np.array(run_twin(TWIN, disable)) for disable in (False, True)]
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-13, atol=1e-15)
