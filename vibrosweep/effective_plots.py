"""Figures of ``vibrosweep effective`` (docs/effective.md).

- :func:`effective_figure`: E*_eff and Δγ_eff against vibration amplitude, one line per
  frequency (the paper's Figs. A1–A2): the model's fits as lines with filled markers, measured
  tests as open markers of the same frequency's colour, both with their 95 % intervals as
  error bars, and the model's input E* and Δγ0 as dashed lines.
- :func:`parity_figure`: the paper's Fig. 6b, measured against predicted pull-off with the
  1:1 line, coloured by frequency, marked by amplitude, measured standard deviations as error
  bars.

Built without pyplot (``matplotlib.figure.Figure``; no global state, Agg when saved), as
:mod:`vibrosweep.plotting` does; matplotlib is imported only here.
"""
from __future__ import annotations

import math

import numpy as np

from .plotting import _new_figure

#: Markers of the amplitudes in the parity plot, in increasing amplitude.
AMPLITUDE_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*", "<", ">", "h", "p")


class NothingToPlot(Exception):
    """The inputs hold nothing this figure can draw (one line saying why)."""


def _model_series(result):
    """{frequency: (amplitudes, rows)} of a product grid's slice (other axes at index 0)."""
    keys = result.keys or result.dims
    amp = [d for d in keys if result.quantity.get(d) == "amplitude"]
    freq = [d for d in keys if result.quantity.get(d) == "frequency"]
    if not amp:
        raise NothingToPlot(f"{result.source}: no amplitude axis to plot against")
    amp = amp[0]
    freq = freq[0] if freq else None
    points_grid = result.dims == ("point",)
    others = [] if points_grid else [d for d in result.dims if d not in (amp, freq)]
    series = {}
    for p in result.points:
        at = dict(zip(result.dims, p.index))
        if any(at[d] != 0 for d in others):
            continue
        f = float(p.axes[freq]) if freq else math.nan
        series.setdefault(f, []).append((float(p.axes[amp]), p.row()))
    note = (" (" + ", ".join(f"{d} = {result.coords[d][0]:g}" for d in others) + ")"
            if others else "")
    return amp, freq, {f: sorted(v, key=lambda x: x[0]) for f, v in sorted(series.items())}, note


def _columns(physical: bool):
    if physical:
        return (("modulus_MPa", "effective modulus E*_eff [MPa]"),
                ("work_of_adhesion_mJ_per_m2", "effective work of adhesion Δγ_eff [mJ/m²]"))
    return (("modulus_ratio", "E*_eff / E*"), ("work_of_adhesion_ratio", "Δγ_eff / Δγ0"))


def _errors(values, cis):
    lo = np.array([v - c[0] if c else np.nan for v, c in zip(values, cis)], dtype=float)
    hi = np.array([c[1] - v if c else np.nan for v, c in zip(values, cis)], dtype=float)
    return np.vstack([np.nan_to_num(lo), np.nan_to_num(hi)])


def effective_figure(result=None, measured=()):
    """E*_eff (left) and Δγ_eff (right) against amplitude, one line per frequency.

    result : :class:`vibrosweep.effective.EffectiveMap` or None; measured : a sequence of
    :class:`vibrosweep.effective.MeasuredFit`. A dimensionless result without measured tests
    is drawn as ratios to E* and Δγ0. Lines carry ``gid`` ``model:<key>:<frequency>`` and
    ``measured:<key>:<frequency>`` so that tests can find them.
    """
    physical = measured or (result is not None and result.physical)
    if result is not None and not result.physical and measured:
        raise NothingToPlot(f"{result.source} is dimensionless and the measured tests are in "
                            "MPa and mJ/m²: plot them separately")
    fig = _new_figure(figsize=(11.0, 4.6), layout="constrained")
    axes = fig.subplots(1, 2)
    colors = {}
    cycle = [c["color"] for c in __import__("matplotlib").rcParams["axes.prop_cycle"]]

    def color(f):
        if f not in colors:
            colors[f] = cycle[len(colors) % len(cycle)]
        return colors[f]

    title = []
    drawn = 0
    if result is not None:
        amp, freq, series, note = _model_series(result)
        for f, pts in series.items():
            pts = [(x, r) for x, r in pts if r["status"] == "fitted"]
            if not pts:
                continue
            x = np.array([p[0] for p in pts])
            for ax, (key, _) in zip(axes, _columns(physical)):
                y = np.array([p[1][key] for p in pts], dtype=float)
                cont = ax.errorbar(x, y, yerr=_errors(y, [p[1][key + "_ci95"] for p in pts]),
                                   color=color(f), marker="o", ms=5, capsize=2, lw=1.5,
                                   label=(f"model, f = {f:g} Hz" if physical else
                                          f"model, f̃ = {f:g}"))
                cont[0].set_gid(f"model:{key}:{f:g}")
            drawn += 1
        ref = [p for p in result.points if p.fit is not None]
        if ref:
            p = ref[0]
            refs = ((p.modulus_ref * 1e-6, p.work_of_adhesion_ref * 1e3) if physical
                    else (1.0, 1.0))
            for ax, value, text in zip(axes, refs, ("input E*", "Δγ0")):
                ax.axhline(value, color="0.5", ls="--", lw=1.0, label=f"model's {text}")
        title.append(f"model: {result.source}{note}")
        x_label = ("vibration amplitude [µm]" if physical else "vibration amplitude X̃_b")
    else:
        x_label = "vibration amplitude [µm]"
    if measured:
        by_f = {}
        for m in measured:
            by_f.setdefault(m.test.frequency, []).append(m.row())
        for f, rows in sorted(by_f.items()):
            rows.sort(key=lambda r: r["amplitude_um"])
            x = np.array([r["amplitude_um"] for r in rows])
            for ax, (key, _) in zip(axes, _columns(True)):
                y = np.array([r[key] for r in rows], dtype=float)
                cont = ax.errorbar(x, y, yerr=_errors(y, [r[key + "_ci95"] for r in rows]),
                                   color=color(f), marker="s", ms=7, mfc="none", ls=":",
                                   capsize=2, label=f"measured, f = {f:g} Hz")
                cont[0].set_gid(f"measured:{key}:{f:g}")
            drawn += 1
        title.append(f"measured: {len(measured)} tests")
    if not drawn:
        raise NothingToPlot("no point or test was fitted: nothing to plot")
    for ax, (_, label) in zip(axes, _columns(physical)):
        ax.set_xlabel(x_label)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ax in axes:
        ax.legend(fontsize=8)
    fig.suptitle("effective JKR properties under vibration — " + "; ".join(title), fontsize=9)
    return fig


def parity_figure(comparison):
    """Measured against predicted pull-off [mN] (Fig. 6b), 1:1 line, colour by frequency,
    marker by amplitude, measured sd as vertical error bars; log axes when the pull-offs span
    more than a factor 10. Points carry ``gid`` ``parity:<amplitude>:<frequency>``.

    comparison : :class:`vibrosweep.effective.PullOffComparison`.
    """
    c = comparison
    fig = _new_figure(figsize=(6.2, 5.6), layout="constrained")
    ax = fig.add_subplot()
    cycle = [v["color"] for v in __import__("matplotlib").rcParams["axes.prop_cycle"]]
    freqs = sorted(set(c.frequency_Hz.tolist()))
    amps = sorted(set(c.amplitude_um.tolist()))
    for k in range(c.measured_mN.size):
        f, a = c.frequency_Hz[k], c.amplitude_um[k]
        sd = c.measured_sd_mN[k]
        cont = ax.errorbar([c.predicted_mN[k]], [c.measured_mN[k]],
                           yerr=None if not np.isfinite(sd) else [[sd], [sd]],
                           color=cycle[freqs.index(f) % len(cycle)],
                           marker=AMPLITUDE_MARKERS[amps.index(a) % len(AMPLITUDE_MARKERS)],
                           ms=7, ls="none", capsize=2)
        cont[0].set_gid(f"parity:{a:g}:{f:g}")
    values = np.concatenate([c.measured_mN, c.predicted_mN])
    values = values[np.isfinite(values) & (values > 0)]
    lo, hi = float(values.min()), float(values.max())
    log = hi / lo > 10
    span = (lo / 1.3, hi * 1.3) if log else (lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo))
    ax.plot(span, span, color="0.3", lw=1.0, ls="--", label="1:1", gid="parity:1:1")
    if log:
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlim(span)
    ax.set_ylim(span)
    ax.set_aspect("equal")
    handles = [ax.plot([], [], "o", color=cycle[i % len(cycle)], ls="none",
                       label=f"{f:g} Hz")[0] for i, f in enumerate(freqs)]
    handles += [ax.plot([], [], AMPLITUDE_MARKERS[i % len(AMPLITUDE_MARKERS)], color="0.4",
                        mfc="none", ls="none", label=f"{a:g} µm")[0]
                for i, a in enumerate(amps)]
    ax.legend(fontsize=8, ncol=2, title="colour: frequency; marker: amplitude",
              title_fontsize=8)
    ax.set_xlabel("predicted pull-off [mN]")
    ax.set_ylabel("measured pull-off [mN]")
    ax.grid(alpha=0.3, which="both")
    ax.set_title(f"measured vs predicted pull-off ({c.measured_mN.size} conditions)\n"
                 f"{c.source}", fontsize=9)
    return fig
