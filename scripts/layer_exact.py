"""Shull's layer fits (vibrosweep.layer) against the exact elasticity solution
(tests/reference/layer_exact.py), for docs/models.md, "Finite layer thickness".

Prints, for a/h on [0, XMAX], the exact flat-punch factor f_c = 2E*a/S and Hertz factor
f_δ = δ_H R/a² of a rigid indenter on a bonded incompressible layer with a no-slip contact,
Shull's fits (layer.compliance_factor, layer.displacement_factor) and their relative
deviations, the frictionless values for comparison, and the Hertz load factor
P_H/(4E*a³/3R) (exact from P_H' = S δ_H'; the model's from the two fits). Then the
convergence of the reference with its resolution, and the closed-form limits.

    PYTHONPATH=. python scripts/layer_exact.py [--xmax 1.5] [--step 0.1] [--json]
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "reference"))
sys.path.insert(0, str(ROOT))

import layer_exact as LE  # tests/reference: the oracle is not part of the package

from vibrosweep import layer


def rows(xs, xmax):
    """One dict per a/h: exact and fitted factors, relative deviations fit/exact − 1."""
    build = LE.hertz_incremental(xmax, bonded=True)
    build_free = LE.hertz_incremental(xmax, bonded=False)
    out = []
    for x in xs:
        fc = 1.0 / LE.inverse_compliance_factor(x, True)
        fc_free = 1.0 / LE.inverse_compliance_factor(x, False)
        fd = float(build.displacement_factor(x)[0])
        fd_free = LE.hertz_frictionless(x) if x > 0 else 1.0
        ph = LE.hertz_load_factor(x, build) if x > 0 else 1.0
        ph_fit = layer.hertz_force(x, 1.0) / x ** 3 if x > 0 else 1.0
        sfc, sfd = layer.compliance_factor(x), layer.displacement_factor(x)
        out.append({"x": x, "fc": fc, "fc_shull": sfc, "fc_dev": sfc / fc - 1.0,
                    "fd": fd, "fd_shull": sfd, "fd_dev": sfd / fd - 1.0,
                    "fc_frictionless": fc_free, "fd_frictionless": fd_free,
                    "fd_frictionless_buildup": float(build_free.displacement_factor(x)[0]),
                    "ph": ph, "ph_fit": ph_fit, "ph_dev": ph_fit / ph - 1.0})
    return out, build.residual


def convergence(x):
    """1/f_c and f_δ at a/h = x at increasing resolution (relative change to the finest)."""
    punch = [(n, p, o, LE.inverse_compliance_factor(x, True, nodes=n, panels_per_unit=p,
                                                    xi_order=o))
             for n, p, o in ((12, 1, 12), (16, 1, 12), (24, 1, 16), (48, 2, 24))]
    build = []
    for deg, pts in ((6, 12), (8, 16), (10, 20), (14, 28)):
        b = LE.hertz_incremental(x, True, degree=deg, points=pts, v_nodes=pts)
        build.append((deg, pts, float(b.displacement_factor(x)[0]), b.residual))
    return punch, build


def limits():
    """Closed-form checks: β1, β1², and the thin-layer cubic coefficients (Richardson in 1/x
    from x = 10, 20, 40)."""
    b1 = LE.linear_coefficient()
    x = 1e-4
    small = {bonded: (LE.inverse_compliance_factor(x, bonded) - 1.0 - b1 * x) / x ** 2
             for bonded in (True, False)}
    thin = {}
    for bonded, lim in ((True, 3 * math.pi / 16), (False, 3 * math.pi / 64)):
        r = [LE.inverse_compliance_factor(x, bonded, nodes=int(6 * x), xi_order=12)
             / x ** 3 / lim for x in (10.0, 20.0, 40.0)]
        r1 = [2 * r[1] - r[0], 2 * r[2] - r[1]]
        thin[bonded] = {"ratios": r, "richardson": (4 * r1[1] - r1[0]) / 3}
    return {"beta1": b1,
            "second_order": {"no_slip": small[True], "frictionless": small[False],
                             "beta1_squared": b1 * b1},
            "thin_cubic": {"no_slip_3pi_16": thin[True], "frictionless_3pi_64": thin[False]}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--xmax", type=float, default=1.5)
    ap.add_argument("--step", type=float, default=0.1)
    ap.add_argument("--json", action="store_true", help="print the rows as JSON at the end")
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    xs = np.round(np.arange(0.0, args.xmax + 1e-9, args.step), 10)
    table, resid = rows(xs, args.xmax)
    print(f"no-slip (full friction) contact, exact vs Shull; build-up residual {resid:.1e}")
    print("  a/h   f_c exact  f_c Shull   dev    f_δ exact  f_δ Shull   dev  "
          " P_H exact  P_H fits   dev  | frictionless f_c  f_δ")
    for r in table:
        print(f"{r['x']:5.2f}  {r['fc']:9.6f}  {r['fc_shull']:9.6f} {100 * r['fc_dev']:+6.2f}%"
              f"  {r['fd']:9.6f}  {r['fd_shull']:9.6f} {100 * r['fd_dev']:+6.2f}%"
              f"  {r['ph']:9.6f}  {r['ph_fit']:9.6f} {100 * r['ph_dev']:+6.2f}%"
              f" | {r['fc_frictionless']:9.6f}  {r['fd_frictionless']:9.6f}")
    worst_c = max(table, key=lambda r: abs(r["fc_dev"]))
    worst_d = max(table, key=lambda r: abs(r["fd_dev"]))
    print(f"max |dev| f_c {100 * abs(worst_c['fc_dev']):.2f}% at a/h = {worst_c['x']:.2f};"
          f" f_δ {100 * abs(worst_d['fd_dev']):.2f}% at a/h = {worst_d['x']:.2f}")
    print("frictionless f_δ, build-up − direct (a test of the build-up): "
          f"{max(abs(r['fd_frictionless_buildup'] - r['fd_frictionless']) for r in table):.1e}")
    punch, build = convergence(args.xmax)
    print(f"convergence at a/h = {args.xmax}: 1/f_c (nodes, panels/unit, ξ order)")
    for n, p, o, v in punch:
        print(f"  {n:3d} {p} {o:2d}  {v:.13f}  {v / punch[-1][3] - 1:+.1e}")
    print("  f_δ (degree, points = v nodes): value, change to finest, residual")
    for deg, pts, v, res in build:
        print(f"  {deg:3d} {pts:3d}  {v:.10f}  {v / build[-1][2] - 1:+.1e}  {res:.1e}")
    lim = limits()
    print(f"β1 = −(2/π)∫(M11 − 1) dt = {lim['beta1']:.10f}; (1/f_c − 1 − β1 x)/x² at x = 1e-4:"
          f" no-slip {lim['second_order']['no_slip']:.5f}, frictionless"
          f" {lim['second_order']['frictionless']:.5f}, β1² = {lim['beta1'] ** 2:.5f}")
    for key, val in lim["thin_cubic"].items():
        print(f"thin layer, (1/f_c)/x³ over {key} at x = 10, 20, 40: "
              + ", ".join(f"{v:.5f}" for v in val["ratios"])
              + f"; Richardson → {val['richardson']:.5f}")
    print(f"wall {time.perf_counter() - t0:.1f} s")
    if args.json:
        print(json.dumps({"rows": table, "limits": lim}, default=float, indent=1))


if __name__ == "__main__":
    main()
