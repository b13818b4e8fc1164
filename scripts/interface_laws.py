"""Pull-off of the rig preset at 300 Hz under each interface law and detachment criterion.

    python scripts/interface_laws.py [--out figures] [--amplitudes 20,40,...] [--format png]

Runs the reference rig (configs/reference_rig.toml, its solver defaults) at 300 Hz over the
amplitudes 20..160 µm with the default law and criterion and with the variants of
:data:`VARIANTS` (``--set`` overrides, as on the command line), prints a Markdown table of
the pull-off [mN] and each point's status, and draws pull-off vs amplitude
(``<out>/interface_laws.<format>``; needs matplotlib). The table in docs/models.md
("Interface laws and detachment criteria") was made by this script.

    python scripts/interface_laws.py --cap-study [--points 60:30000,80:30000,40:3000]
                                     [--rtols 1e-6,1e-7,1e-8] [--widths 1e-3,1e-4,1e-5]

measures the truncated law's exact cap against its former regularisation (docs/models.md, "The
exact cap, measured") at rig points amplitude [µm]:v_C [µm/s]: the exact cap with the solver
defaults (``auto``, its error estimate), then brute force (``dopri5``, no error estimate) at
each of ``--rtols``, and the regularisation (law code ``physics.REGULARISED_TRUNCATED_CODE``)
at each ε of ``--widths`` at the default rtol, all in one run: pull-off [mN], status,
detachment time, wall [s].
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

from vibrosweep import kernel as K
from vibrosweep.config import load_config
from vibrosweep.physics import REGULARISED_TRUNCATED_CODE, law_pole
from vibrosweep.solvers import HistoryOptions, solve
from vibrosweep.solvers.dopri5 import Workspace, result_from_workspace, run_kernel

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "reference_rig.toml"
AMPLITUDES_UM = (20.0, 40.0, 60.0, 80.0, 100.0, 120.0, 160.0)
#: label -> config overrides
VARIANTS = {
    "default (Gent–Schultz, instability)": [],
    "truncated, v_C = 3 mm/s": ["interface.law=truncated",
                                "interface.critical_speed_um_per_s=3000"],
    "truncated, v_C = 30 mm/s": ["interface.law=truncated",
                                 "interface.critical_speed_um_per_s=30000"],
    "bounded, Λ = 1.6 (4.5/2.8 MPa)": ["interface.law=bounded",
                                       "interface.max_toughening=1.607"],
    "bounded, Λ = 100": ["interface.law=bounded", "interface.max_toughening=100"],
    "bounded, Λ = 1000": ["interface.law=bounded", "interface.max_toughening=1000"],
    "truncated, v_C = 300 mm/s": ["interface.law=truncated",
                                  "interface.critical_speed_um_per_s=300000"],
    "strength, 0.07 MPa": ["detachment.criterion=strength",
                           "detachment.max_mean_stress_MPa=0.07"],
    "strength, 0.1 MPa": ["detachment.criterion=strength",
                          "detachment.max_mean_stress_MPa=0.1"],
}


def pull_offs(overrides, amplitudes, frequency_hz=300.0):
    """[(amplitude_um, pull-off [mN], status label, wall [s])] of the rig with ``overrides``."""
    amps = "[" + ", ".join(f"{a!r}" for a in amplitudes) + "]"
    cfg = load_config(CONFIG, [*overrides, f"grid.amplitude_um={amps}",
                               f"grid.frequency_Hz={frequency_hz!r}"])
    rows = []
    for i in range(cfg.grid.size):
        scene = cfg.grid.scene(i)
        t0 = time.perf_counter()
        result = solve(scene.params, scene.protocol, scene.vibration, cfg.solver)
        rows.append((amplitudes[i], result.pull_off * scene.scales.force * 1e3,
                     result.status.label, time.perf_counter() - t0))
    return rows


def _regularised(scene, options, width):
    """A dopri5 run of ``scene`` under the truncated law's former regularisation of width ε."""
    p = scene.params
    ws = Workspace(p, scene.protocol, scene.vibration, options, HistoryOptions())
    ws.m[K.M_LAW] = REGULARISED_TRUNCATED_CODE
    ws.m[K.M_MAX_TOUGH] = law_pole(p.law, p.v0, p.alpha, p.critical_speed, None, width=width)
    status = run_kernel(ws, options, time.perf_counter() + options.max_wall_seconds)
    return result_from_workspace(ws, status, 0.0, "dopri5")


def cap_study(points, rtols, widths):
    """Rows (label, pull-off [mN], status, t_detach [-], wall [s]) per rig point
    (amplitude µm, v_C µm/s): see the module docstring."""
    table = {}
    for amplitude, speed in points:
        cfg = load_config(CONFIG, ["interface.law=truncated",
                                   f"interface.critical_speed_um_per_s={speed!r}",
                                   f"grid.amplitude_um=[{amplitude!r}]", "grid.frequency_Hz=[300.0]"])
        scene = cfg.grid.scene(0)
        runs = [("exact, auto (defaults)", None, cfg.solver)]
        for rtol in rtols:
            runs.append((f"exact, dopri5, rtol {rtol:g}", None,
                         replace(cfg.solver, method="dopri5", error_estimate=False, rtol=rtol,
                                 atol=cfg.solver.atol * rtol / cfg.solver.rtol)))
        brute = replace(cfg.solver, method="dopri5", error_estimate=False)
        runs += [(f"regularised ε = {w:g}, dopri5, rtol {brute.rtol:g}", w, brute) for w in widths]
        rows = []
        for label, width, options in runs:
            t0 = time.perf_counter()
            if width is None:
                result = solve(scene.params, scene.protocol, scene.vibration, options)
            else:
                result = _regularised(scene, options, width)
            rows.append((label, result.pull_off * scene.scales.force * 1e3, result.status.label,
                         result.t_detach, time.perf_counter() - t0))
            print(amplitude, speed, rows[-1], file=sys.stderr, flush=True)
        table[(amplitude, speed)] = rows
    print("| point | run | pull-off [mN] | status | t̃_detach | wall [s] |")
    print("|---|---|---:|---|---:|---:|")
    for (amplitude, speed), rows in table.items():
        for label, pull_off, status, t_detach, wall in rows:
            print(f"| {amplitude:g} µm, v_C = {speed / 1000:g} mm/s | {label} | {pull_off:.2f} | "
                  f"{status} | {t_detach:.1f} | {wall:.1f} |")
    return table


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("figures"))
    parser.add_argument("--amplitudes", default=",".join(f"{a:g}" for a in AMPLITUDES_UM))
    parser.add_argument("--format", choices=("png", "pdf"), default="png")
    parser.add_argument("--no-plot", action="store_true")
    parser.add_argument("--only", default="", help="run the variants whose label contains this")
    parser.add_argument("--cap-study", action="store_true",
                        help="the exact cap against the former regularisation (see above)")
    parser.add_argument("--points", default="60:30000,80:30000,40:3000")
    parser.add_argument("--rtols", default="1e-6,1e-7,1e-8")
    parser.add_argument("--widths", default="1e-3,1e-4,1e-5")
    args = parser.parse_args()
    if args.cap_study:
        points = [tuple(float(v) for v in p.split(":")) for p in args.points.split(",")]
        cap_study(points, [float(r) for r in args.rtols.split(",") if r],
                  [float(w) for w in args.widths.split(",") if w])
        return 0
    amplitudes = [float(a) for a in args.amplitudes.split(",")]
    table = {}
    for label, overrides in VARIANTS.items():
        if args.only not in label:
            continue
        table[label] = pull_offs(overrides, amplitudes)
        print(label, [(a, round(p, 3), s, round(w, 1)) for a, p, s, w in table[label]],
              file=sys.stderr, flush=True)
    print("| variant | " + " | ".join(f"{a:g} µm" for a in amplitudes) + " |")
    print("|---|" + "---:|" * len(amplitudes))
    for label, rows in table.items():
        cells = [(f"{p:.1f}" if math.isfinite(p) else "–") + ("" if s == "detached" else f" ({s})")
                 for _, p, s, _ in rows]
        print(f"| {label} | " + " | ".join(cells) + " |")
    if args.no_plot:
        return 0
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, rows in table.items():
        ax.plot([r[0] for r in rows], [r[1] for r in rows], "o-", label=label)
    ax.set_xlabel("vibration amplitude [µm]")
    ax.set_ylabel("pull-off force [mN]")
    ax.set_title("reference rig, 300 Hz: interface laws and detachment criteria")
    ax.legend(fontsize=7)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"interface_laws.{args.format}"
    fig.savefig(path, dpi=150, bbox_inches="tight")
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
