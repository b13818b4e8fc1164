"""The cycle-skipping method's compiled corrector and its approach to the fold, and the cheap
error estimate's checkpoint and drop record, against independent values: the plain-Python
Newton iteration and numpy's matrix power, the closed-form square-root law, an uninterrupted
run, and a tight-tolerance solution of the reference rig."""
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from vibrosweep import kernel as K
from vibrosweep.config import load_config
from vibrosweep.parameters import DimensionlessParameters, Protocol, Vibration
from vibrosweep.solvers import HistoryOptions, SolverOptions, solve
from vibrosweep.solvers.dopri5 import Workspace, run_kernel
from vibrosweep.solvers.envelope import _EnvelopeRun, solve_envelope, tail_error_estimate
from vibrosweep.solvers.periodic import PeriodMap, StateNorm

STUDY = DimensionlessParameters(k=0.0774, zeta=0.0317, v0=9.168e-4, alpha=0.531,
                                preload=-6.547, rate=-0.1)
STUDY_PROTOCOL = Protocol(50.0, 100.0)
STUDY_VIBRATION = Vibration(8.0, 16.62)


def _python_newton(phi, z, known, weight, n, norm, iterations):
    """The corrector's Newton iteration as the envelope method had it in plain Python (numpy's
    solve, the PeriodMap wrapper): the twin of kernel.corrector_newton."""
    for it in range(iterations):
        code, yz, mono, abar, fbar = phi(z, n, replay=it > 0)
        if code != K.OP_OK:
            return False, z, None
        dz = np.linalg.solve(mono - weight * np.eye(3), -(yz - (known + weight * z)))
        z = z + dz
        if norm(dz, z) < 0.05:
            return True, z, mono
    return False, z, None


def test_compiled_corrector_matches_the_python_newton_iteration():
    """One corrector solve on the study scene's orbit (a backward-Euler weight, a 'known'
    part made from a perturbed state): the compiled iteration and the plain-Python one take
    the same evaluations to the same Z within 1e-12 (only the 3×3 solves differ: Gaussian
    elimination against LAPACK's LU, both with partial pivoting)."""
    options = SolverOptions()
    ws = Workspace(STUDY, STUDY_PROTOCOL, STUDY_VIBRATION, options, HistoryOptions())
    run_kernel(ws, options, math.inf, STUDY_PROTOCOL.vibration_on + 40 * ws.period)
    y0 = ws.y[:3].copy()
    norm = StateNorm(1e-4, 1e-7, STUDY_VIBRATION.amplitude, STUDY_VIBRATION.frequency)
    weight = 1.5
    known = (1.0 - weight) * y0 * (1.0 + 1e-4)
    n = 40
    twin = PeriodMap(ws, options)
    ok_py, z_py, mono_py = _python_newton(twin, y0.copy(), known, weight, n, norm, 6)
    phi = PeriodMap(ws, options)
    z = y0.copy()
    mono = np.empty((3, 3))
    updates = np.full(6, np.nan)
    code, abar, fbar, evaluations = K.corrector_newton(
        z, known, weight, phi.time(n), phi.time(n + 1), phi.m, phi.opts, phi.stats, phi.steps,
        phi.y, mono, norm.packed(), 6, 0.0, updates)
    assert ok_py and code == K.CN_CONVERGED
    assert evaluations == twin.evaluations
    np.testing.assert_allclose(z, z_py, rtol=1e-12)
    np.testing.assert_allclose(mono, mono_py, rtol=1e-10, atol=1e-12)
    assert math.isfinite(abar) and math.isfinite(fbar)


@pytest.mark.parametrize("past_nodes", [(30,), (22, 30)])
def test_macro_corrector_is_the_corrector_its_error_and_multipliers(past_nodes):
    """kernel.macro_corrector against its parts called one by one from Python (the envelope
    method's former corrector: Lagrange weights, corrector_newton, the error norm, the
    multipliers): the same Z, error, local error and multipliers, to the bit."""
    from vibrosweep.solvers.envelope import _lagrange_weights

    options = SolverOptions()
    ws = Workspace(STUDY, STUDY_PROTOCOL, STUDY_VIBRATION, options, HistoryOptions())
    past = []
    for n in past_nodes:
        run_kernel(ws, options, math.inf, STUDY_PROTOCOL.vibration_on + n * ws.period)
        past.append((n, ws.y[:3].copy()))
    n_new = past_nodes[-1] + 8
    pred = past[-1][1] * (1.0 + 1e-5)
    divisor = len(past) + 1
    norm = StateNorm(3e-5, 3e-8, STUDY_VIBRATION.amplitude, STUDY_VIBRATION.frequency)

    phi = PeriodMap(ws, options)
    w = _lagrange_weights([n for n, _ in past] + [n_new], n_new + 1)
    known = w[0] * past[0][1]
    for wk, (_, yk) in zip(w[1:-1], past[1:]):
        known = known + wk * yk
    z_parts, mono_parts = pred.copy(), np.empty((3, 3))
    code, abar, fbar, evaluations = K.corrector_newton(
        z_parts, known, w[-1], phi.time(n_new), phi.time(n_new + 1), phi.m, phi.opts,
        phi.stats, phi.steps, phi.y, mono_parts, norm.packed(), 6, 0.0, np.full(6, np.nan))
    assert code == K.CN_CONVERGED

    phi = PeriodMap(ws, options)
    z, local, mono = np.empty(3), np.empty(3), np.empty((3, 3))
    (n_a, y_a), (n_b, y_b) = past[0], past[-1]
    out = K.macro_corrector(pred, len(past), n_a, y_a, n_b, y_b, n_new, divisor,
                            phi.time(n_new), phi.time(n_new + 1), phi.m, phi.opts, phi.stats,
                            phi.steps, phi.y, mono, norm.packed(), 6, 0.0,
                            np.full(6, np.nan), z, local)
    assert out[:4] == (code, abar, fbar, evaluations)
    assert np.array_equal(z, z_parts) and np.array_equal(mono, mono_parts)
    assert np.array_equal(local, (z_parts - pred) / divisor)
    assert out[4] == norm(z_parts - pred, z_parts) / divisor
    assert out[5:] == K.multipliers(mono_parts)


def test_compiled_state_norm_is_state_norm_to_the_bit():
    rng = np.random.default_rng(3)
    norm = StateNorm(1e-4, 1e-7, 8.0, 16.62)
    packed = norm.packed()
    for _ in range(50):
        v, ref = rng.normal(size=3) * 1e-3, rng.normal(size=3) * 10.0
        assert K.state_norm(v, ref, packed) == norm(v, ref)


@pytest.mark.parametrize("power", [0, 1, 2, 7, 64, 1001])
def test_propagated_error_is_the_matrix_power(power):
    rng = np.random.default_rng(power)
    mono = rng.normal(size=(3, 3))
    mono *= 0.97 / np.abs(np.linalg.eigvals(mono)).max()
    error, local = rng.normal(size=3), rng.normal(size=3) * 1e-3
    out = np.empty(3)
    K.propagate_error(mono, power, error, local, out)
    expected = np.linalg.matrix_power(mono, power) @ error + local
    np.testing.assert_allclose(out, expected, rtol=1e-11, atol=1e-14)


def test_fold_ahead_recovers_a_square_root_law():
    """Multipliers on an exact law 1 − μ = c sqrt(n_f − n): the fold and c are recovered to
    rounding, and the damping is the closed form (2/3) c Δ^(3/2)."""
    c, n_f = 0.0073, 264260.0
    nodes = [263700, 263932, 264025, 264111]
    mus = [1.0 - c * math.sqrt(n_f - n) for n in nodes]
    fold = _EnvelopeRun.fold_ahead(None, list(zip(nodes[:-1], mus[:-1])), nodes[-1], mus[-1])
    assert fold["ahead"] == pytest.approx(n_f - nodes[-1], rel=1e-9)
    assert fold["c"] == pytest.approx(c, rel=1e-9)
    assert fold["damping"] == pytest.approx((2 / 3) * c * (n_f - nodes[-1]) ** 1.5, rel=1e-9)
    assert _EnvelopeRun.fold_ahead(None, [], nodes[-1], mus[-1]) is None
    assert _EnvelopeRun.fold_ahead(None, [(nodes[0], 0.95)], nodes[-1], 0.9) is None  # falling


def test_a_run_continued_from_a_snapshot_is_the_uninterrupted_run():
    """Workspace.snapshot / restore: the study scene stopped mid-unloading, copied into a
    fresh workspace and continued, ends with the uninterrupted run's pull-off, its time and
    the detachment time, to the bit."""
    options = SolverOptions()
    whole = Workspace(STUDY, STUDY_PROTOCOL, STUDY_VIBRATION, options, HistoryOptions())
    run_kernel(whole, options, math.inf, 2000.0)
    snapshot = whole.snapshot()
    status = run_kernel(whole, options, math.inf)
    copy = Workspace(STUDY, STUDY_PROTOCOL, STUDY_VIBRATION, options, HistoryOptions())
    copy.restore(snapshot)
    assert run_kernel(copy, options, math.inf) == status
    for slot in (K.W_MAXM, K.W_TMAXM, K.W_TDET):
        assert copy.work[slot] == whole.work[slot]


@pytest.fixture(scope="module")
def rig_point():
    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "reference_rig.toml",
                      ["grid.amplitude_um=[100.0]", "grid.frequency_Hz=[300.0]"])
    return cfg.params, cfg.protocol, Vibration(cfg.amplitudes[0], cfg.frequencies[0]), cfg.solver


def test_the_drop_record_does_not_change_the_estimate(rig_point):
    """The estimate's tail stops after the first solve's moving average has dropped (the drop
    record, kernel.W_TABOVE*): run on to detachment instead, its maximum is the same, to the
    bit (the stop lies after it)."""
    params, protocol, vibration, options = rig_point
    options = replace(options, error_estimate=False)
    record: dict = {}
    first = solve_envelope(params, protocol, vibration, options, tail_record=record,
                           drop_gap=1e-3)
    assert all(math.isfinite(t) and first.t_pull_off < t < record["t_detach"]
               for t in record["t_above"])
    stopped = tail_error_estimate(params, protocol, vibration, options, record, math.inf)
    whole = tail_error_estimate(params, protocol, vibration, options,
                                dict(record, t_above=[math.nan] * len(record["t_above"])),
                                math.inf)
    assert stopped == whole


def test_the_checkpointed_estimate_is_the_true_error_on_the_rig(rig_point):
    """The rig point (100 µm, 300 Hz) at the defaults: its estimate starts from the tail's
    checkpoint before the fold (the snapshot is taken), and is within 0.5-2x of the true
    error against the same point at rtol 1e-10 (measured 0.82-0.86)."""
    params, protocol, vibration, options = rig_point
    record: dict = {}
    solve_envelope(params, protocol, vibration, replace(options, error_estimate=False),
                   tail_record=record, drop_gap=1e-3)
    assert record["snapshot"] is not None
    res = solve(params, protocol, vibration, options)
    ref = solve(params, protocol, vibration,
                SolverOptions(rtol=1e-10, atol=1e-13, error_estimate=False))
    true_error = abs(res.pull_off - ref.pull_off)
    assert true_error > 1e-7 * ref.pull_off  # well above the reference's own error
    assert 0.5 * true_error <= res.pull_off_error <= 2.0 * true_error


def test_a_period_four_response_on_a_thin_layer_is_found_and_is_a_fixed_point_of_four_periods():
    """The rig on a 3 mm layer at 80 µm, 300 Hz responds with a period-4 orbit (the period
    boundaries' states repeat every 4 periods; the dwell's one-period Newton leaves the
    contact's domain). The dwell's check finds m = 4, and independently Newton on the
    four-period map Φ⁴ from the state converges to a stable fixed point (multiplier < 1),
    while the half-space at the same point repeats every period (m = 0: no subharmonic)."""
    import time

    from vibrosweep.solvers.periodic import fixed_point
    root = Path(__file__).resolve().parents[2] / "configs" / "reference_rig.toml"
    for layer, expected in (("contact.layer_thickness_mm=3.0", 4), (None, 0)):
        overrides = ["grid.amplitude_um=[80.0]", "grid.frequency_Hz=[300.0]"]
        cfg = load_config(root, overrides + ([layer] if layer else []))
        vibration = Vibration(cfg.amplitudes[0], cfg.frequencies[0])
        run = _EnvelopeRun(cfg.params, cfg.protocol, vibration, cfg.solver, HistoryOptions(),
                           time.perf_counter(), math.inf)
        assert run.resolve_to(run.t(120)) is None
        assert run.subharmonic(120, 10 ** 6) == expected
        if expected:
            phi = PeriodMap(run.ws, cfg.solver, expected)
            fp = fixed_point(phi, run.ws.y[:3].copy(), 128 // expected, run.scale, 1e-3, 8)
            assert fp.converged and fp.multiplier < 1.0
