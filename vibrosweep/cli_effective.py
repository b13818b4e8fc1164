"""``vibrosweep effective``: effective JKR properties under vibration (docs/effective.md).

Parse, call :mod:`vibrosweep.effective` and :mod:`vibrosweep.effective_plots`, report: the
table or JSON rows on stdout, messages on stderr. Exit codes: 0 done (points that cannot be
fitted are rows with status ``skipped`` and a message); 2 bad usage, a file without averaged
histories, a campaign or data file that cannot be used (one line naming the file and the key,
column or line).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import click

from .effective import (EffectiveDataError, fit_campaign_tests, fit_result_file,
                        load_vibrating_campaign, read_pull_offs, write_effective)

FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


class EffectiveBadInput(click.ClickException):
    """One line on stderr, exit code 2."""

    exit_code = 2


def _say(message: str, quiet: bool) -> None:
    if not quiet:
        click.echo(message, err=True)


def _figure_path(option: str, path: Path | None) -> None:
    if path is not None and path.suffix.lower() not in FIGURE_SUFFIXES:
        raise EffectiveBadInput(f"{option} {path}: unsupported figure type "
                                f"{path.suffix or '(none)'!r}: use .png, .pdf or .svg")


def _interval(ci) -> str:
    return f"[{ci[0]:.4g}, {ci[1]:.4g}]" if ci else ""


def _point_label(r) -> str:
    """A row's point: a measured test's id, else its axes."""
    if "id" in r:
        return f"{r['id']} ({r['amplitude_um']:g} µm, {r['frequency_Hz']:g} Hz)"
    return " ".join(f"{k}={v:g}" for k, v in r.items() if k in r.get("_axes", ()))


def _table(rows, physical: bool) -> str:
    """A plain-text table of the JSON rows."""
    lines = []
    labels = [_point_label(r) for r in rows]
    w = max([28, *map(len, labels)])
    if physical:
        lines.append(f"{'point':<{w}} {'E*_eff MPa':>10} {'95 %':>18} {'dgamma_eff mJ/m2':>16} "
                     f"{'95 %':>20} {'rms mN':>7} {'window s':>16} {'n':>6}")
    else:
        lines.append(f"{'point':<{w}} {'E*_eff/E*':>10} {'95 %':>18} {'dgamma_eff/dgamma0':>18} "
                     f"{'95 %':>20} {'rms':>8} {'window':>18} {'n':>6}")
    for r, point in zip(rows, labels):
        if r["status"] != "fitted":
            lines.append(f"{point:<{w}} skipped: {r['message']}")
            continue
        if physical:
            lines.append(
                f"{point:<{w}} {r['modulus_MPa']:>10.4g} {_interval(r['modulus_MPa_ci95']):>18} "
                f"{r['work_of_adhesion_mJ_per_m2']:>16.5g} "
                f"{_interval(r['work_of_adhesion_mJ_per_m2_ci95']):>20} "
                f"{r['residual_rms_mN']:>7.3g} "
                f"{r['window_start_s']:>7.3g}-{r['window_end_s']:<8.5g} {r['samples']:>6}")
        else:
            lines.append(
                f"{point:<{w}} {r['modulus_ratio']:>10.4g} "
                f"{_interval(r['modulus_ratio_ci95']):>18} {r['work_of_adhesion_ratio']:>18.5g} "
                f"{_interval(r['work_of_adhesion_ratio_ci95']):>20} {r['residual_rms']:>8.3g} "
                f"{r['window_start']:>8.4g}-{r['window_end']:<9.6g} {r['samples']:>6}")
    return "\n".join(lines)


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, list):
        return [_json_safe(v) for v in value]
    return value


@click.command("effective", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("result", required=False, type=click.Path(dir_okay=False, path_type=Path))
@click.option("--campaign", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Measured vibrating tests (TOML/YAML, the conventions of `vibrosweep fit`, "
                   "each test with amplitude_um and frequency_Hz): fitted the same way.")
@click.option("--json", "as_json", is_flag=True,
              help="One JSON object per point (and per measured test) on stdout.")
@click.option("--plot", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Figure of E*_eff and dgamma_eff against amplitude, one line per frequency "
                   "(.png, .pdf, .svg).")
@click.option("--pull-offs", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="CSV of measured pull-offs (amplitude_um, frequency_Hz, pull_off_mN, "
                   "pull_off_sd_mN) for --parity.")
@click.option("--parity", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Fig. 6b: measured against predicted pull-off (needs RESULT and "
                   "--pull-offs).")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the fits to this HDF5 file (refused if it exists, unless "
                   "--overwrite).")
@click.option("--overwrite", is_flag=True, help="Replace an existing --output file.")
@click.option("-q", "--quiet", is_flag=True, help="No messages on stderr.")
def effective(result, campaign, as_json, plot, pull_offs, parity, output, overwrite, quiet):
    """Effective JKR properties E*_eff and dgamma_eff of vibrating unloading curves.

    RESULT is a file of `vibrosweep run` with averaged histories (`--set
    output.histories=averaged`): every detached point's period-averaged unloading curve is
    fitted with F = -4 E*_eff a^3/(3R) + sqrt(8 pi dgamma_eff E*_eff a^3), from the kink's
    end (50/omega_n after unloading starts) to the pull-off. A dimensionless file gives
    E*_eff/E* and dgamma_eff/dgamma0.
    """
    if result is None and campaign is None:
        raise EffectiveBadInput("give a RESULT file, --campaign, or both")
    if parity is not None and (result is None or pull_offs is None):
        raise EffectiveBadInput("--parity needs a RESULT file and --pull-offs CSV")
    if pull_offs is not None and parity is None:
        raise EffectiveBadInput("--pull-offs is read for --parity FIGURE: give it")
    _figure_path("--plot", plot)
    _figure_path("--parity", parity)
    if output is not None and output.exists() and not overwrite:
        raise EffectiveBadInput(f"{output}: exists: give --overwrite to replace it, or another "
                                "-o")
    try:
        fitted = fit_result_file(result) if result is not None else None
        measured = (fit_campaign_tests(load_vibrating_campaign(campaign))
                    if campaign is not None else ())
        comparison = read_pull_offs(pull_offs, result) if parity is not None else None
    except EffectiveDataError as exc:
        raise EffectiveBadInput(str(exc)) from None

    rows = []
    if fitted is not None:
        if not fitted.physical:
            _say(f"{result}: a dimensionless file: E*_eff/E* and dgamma_eff/dgamma0 (the "
                 "model's E* and dgamma0 have no physical value here)", quiet)
        for p in fitted.points:
            row = p.row()
            if as_json:
                click.echo(json.dumps({k: _json_safe(v) for k, v in row.items()}))
            else:
                row["_axes"] = (*fitted.dims, *(k for k in fitted.keys if k not in fitted.dims))
                rows.append(row)
        skipped = sum(p.fit is None for p in fitted.points)
        if skipped:
            _say(f"{result}: {skipped} of {len(fitted.points)} points not fitted (see their "
                 "messages)", quiet)
        if not as_json:
            click.echo(_table(rows, fitted.physical))
    if measured:
        if as_json:
            for m in measured:
                click.echo(json.dumps({**{k: _json_safe(v) for k, v in m.row().items()},
                                       "source": "measured"}))
        else:
            if fitted is not None:
                click.echo("")
            click.echo(f"measured ({campaign}):")
            click.echo(_table([m.row() for m in measured], True))
    if output is not None:
        try:
            write_effective(output, fitted, measured)
        except OSError as exc:
            raise EffectiveBadInput(f"{output}: cannot write: {exc}") from None
        _say(f"wrote {output}", quiet)
    if plot is not None or parity is not None:
        from . import effective_plots
        try:
            if plot is not None:
                fig = effective_plots.effective_figure(fitted, measured)
                fig.savefig(plot, dpi=120)
                _say(f"wrote {plot}", quiet)
            if parity is not None:
                fig = effective_plots.parity_figure(comparison)
                fig.savefig(parity, dpi=120)
                _say(f"wrote {parity}", quiet)
        except effective_plots.NothingToPlot as exc:
            raise EffectiveBadInput(str(exc)) from None
        except OSError as exc:
            raise EffectiveBadInput(f"cannot write the figure: {exc}") from None
