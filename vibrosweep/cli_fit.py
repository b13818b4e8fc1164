"""Command-line interface of the characterisation: ``vibrosweep fit`` and ``vibrosweep synth``.

Parse, call :mod:`vibrosweep.characterisation`, report: the results on stdout, messages on
stderr. Exit codes: 0 done; 1 the fit did not converge (``fit``) or a synthetic test did not
detach (``synth``); 2 bad usage, campaign or data (one line on stderr naming the file, the key
or column and what is allowed).

Both are plain click commands; the ``vibrosweep`` group adds them with ``main.add_command``.
"""
from __future__ import annotations

import math
from pathlib import Path

import click

from .version import __version__
from .characterisation import (CampaignError, FitError, calibrate, campaign_fingerprint,
                               load_campaign, read_campaign_data, with_settings)
from .characterisation.campaign import SynthSettings
from .config import ConfigError, load_config
from .ensemble import EnsembleError, ensemble_json, write_ensemble


class FitBadInput(click.ClickException):
    """A campaign, data file or option problem: one line, exit code 2."""

    exit_code = 2


class FitFailed(click.ClickException):
    """The fit did not converge, or a synthetic test failed: exit code 1."""

    exit_code = 1


def _say(message: str, quiet: bool) -> None:
    if not quiet:
        click.echo(message, err=True)


def _load(path: Path):
    try:
        return load_campaign(path)
    except CampaignError as exc:
        raise FitBadInput(str(exc)) from None


def _truth(campaign):
    s = campaign.synth
    if s is None:
        return None
    return {"modulus": s.modulus, "work_of_adhesion": s.work_of_adhesion, "v0": s.v0,
            "alpha": s.alpha}


@click.command("fit", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("campaign", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True,
              help="Print the result as one JSON document on stdout instead of the table.")
@click.option("--write-params", "params_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Write a complete run config (TOML) with the fitted "
              "parameters, for `vibrosweep run`.")
@click.option("--template", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Physical run config to take the rig, protocol and grid from for "
              "--write-params [default: the reference rig].")
@click.option("--effective-modulus-MPa", "effective_modulus", type=float, default=None,
              help="E*_eff under vibration for --write-params [default: the template's; "
              "the reference rig's 4.5 MPa].")
@click.option("--plot", "plot_file", type=click.Path(dir_okay=False, path_type=Path),
              default=None, help="Draw dgamma_eff vs crack speed with the fit (png, pdf, svg).")
@click.option("--bootstrap", type=click.IntRange(min=0), default=None,
              help="Bootstrap-over-tests replicates [default: the campaign's fit.bootstrap, "
              "200]; 0 skips it.")
@click.option("--method", type=click.Choice(["joint", "two_step"]), default=None,
              help="joint: E*_0, dgamma0, v0, alpha together; two_step: E*_0, dgamma0 from "
              "step 1 only [default: the campaign's fit.method, joint].")
@click.option("--write-ensemble", "ensemble_file",
              type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the fit file (JSON: the --json document, with the covariance and "
              "the bootstrap replicates) for ensembles of runs; see docs/fit.md.")
@click.option("--overwrite", is_flag=True,
              help="Replace an existing --write-params or --write-ensemble file.")
@click.option("-q", "--quiet", is_flag=True, help="No messages on stderr.")
def fit(campaign, as_json, params_file, template, effective_modulus, plot_file, bootstrap,
        method, ensemble_file, overwrite, quiet):
    """Calibrate Gent-Schultz and quasi-static JKR from the unloading tests of CAMPAIGN.

    CAMPAIGN (TOML or YAML) names the sphere and the tests' data files (CSV or HDF5); see
    docs/fit.md. Prints the fitted E*_0, dgamma0, v0 and alpha with 95 % intervals, the
    goodness of fit and the crack-speed range the fit covers. --json prints, and
    --write-ensemble FILE.json writes, the fit file: the values, their covariance, the
    bootstrap replicates and the campaign's fingerprint.
    """
    from .characterisation.report import (plot_fit, result_json, run_config_text,
                                          summary_table)

    if effective_modulus is not None and not (math.isfinite(effective_modulus)
                                              and effective_modulus > 0):
        raise FitBadInput(f"--effective-modulus-MPa = {effective_modulus!r}: must be a number "
                          "> 0 [MPa]")
    if template is not None and params_file is None:
        raise FitBadInput("--template needs --write-params FILE")
    if effective_modulus is not None and params_file is None:
        raise FitBadInput("--effective-modulus-MPa needs --write-params FILE")
    if params_file is not None and params_file.exists() and not overwrite:
        raise FitBadInput(f"{params_file}: exists: use --overwrite to replace it, or another "
                          "--write-params file")
    if params_file is not None and params_file.suffix.lower() != ".toml":
        raise FitBadInput(f"--write-params {params_file}: must be a .toml file")
    if ensemble_file is not None and ensemble_file.exists() and not overwrite:
        raise FitBadInput(f"{ensemble_file}: exists: use --overwrite to replace it, or another "
                          "--write-ensemble file")
    if ensemble_file is not None and ensemble_file.suffix.lower() != ".json":
        raise FitBadInput(f"--write-ensemble {ensemble_file}: must be a .json file")
    template_sections = None
    if template is not None:
        try:
            cfg = load_config(template)
        except ConfigError as exc:
            raise FitBadInput(f"--template: {exc}") from None
        if cfg.units != "physical":
            raise FitBadInput(f"{template}: parameters.units = {cfg.units!r}: --template must "
                              "be a physical config")
        template_sections = cfg.resolved

    spec = _load(campaign)
    changes = {}
    if bootstrap is not None:
        changes["bootstrap"] = bootstrap
    if method is not None:
        changes["method"] = method
    spec = with_settings(spec, **changes) if changes else spec
    try:
        data = read_campaign_data(spec)
        _say(f"{campaign}: {len(data)} tests read; fitting (method {spec.fit.method}, "
             f"bootstrap {spec.fit.bootstrap})", quiet)
        result = calibrate(spec, data)
        fingerprint = (campaign_fingerprint(spec)
                       if as_json or ensemble_file is not None else None)
    except CampaignError as exc:
        raise FitBadInput(str(exc)) from None
    except FitError as exc:
        raise FitFailed(f"{campaign}: {exc}") from None

    truth = _truth(spec)
    doc = (result_json(result, spec, truth, fingerprint)
           if as_json or ensemble_file is not None else None)
    if as_json:
        click.echo(ensemble_json(doc), nl=False)
    else:
        click.echo(summary_table(result, spec, truth))
    if ensemble_file is not None:
        try:
            write_ensemble(ensemble_file, doc, overwrite=overwrite)
        except EnsembleError as exc:
            raise FitBadInput(str(exc)) from None
        replicates = (f"{result.bootstrap_ok} bootstrap replicates" if result.bootstrap_ok else
                      "no bootstrap replicates: draw = 'covariance' only")
        _say(f"wrote {ensemble_file} ({replicates}; fingerprint {fingerprint[:19]}...)",
             quiet)
    if params_file is not None:
        try:
            text = run_config_text(result, spec, template_sections,
                                   str(template) if template else "",
                                   None if effective_modulus is None else effective_modulus * 1e6)
        except ValueError as exc:
            raise FitFailed(f"--write-params {params_file}: {exc}") from None
        try:
            params_file.parent.mkdir(parents=True, exist_ok=True)
            params_file.write_text(text, encoding="utf-8")
        except OSError as exc:
            raise FitBadInput(f"{params_file}: cannot write: {exc.strerror or exc}") from None
        _say(f"wrote {params_file} (run it with: vibrosweep run {params_file})", quiet)
    if plot_file is not None:
        try:
            plot_fit(result, plot_file, title=spec.name or str(campaign))
        except (OSError, ValueError) as exc:
            raise FitBadInput(f"--plot {plot_file}: cannot write: {exc}") from None
        _say(f"wrote {plot_file}", quiet)


@click.command("synth", context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("campaign", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Noise seed [default: the campaign's synth.seed, 0].")
@click.option("--overwrite", is_flag=True, help="Replace data files that exist.")
@click.option("-q", "--quiet", is_flag=True, help="No messages on stderr.")
def synth(campaign, seed, overwrite, quiet):
    """Write synthetic characterisation data for the tests of CAMPAIGN, from the model.

    Each test is the full model without vibration on the rig of the campaign's [synth]
    section (default: the reference rig with E*_0 = 2.8 MPa), unloaded from rest at its
    preload at the test's rate, recorded by a 10 fps camera (pixel-quantised radii) and a
    1 mN load cell, in the columns, units and force sign the campaign declares.
    """
    from dataclasses import replace

    from .characterisation.synth import synthesise_campaign, write_tests

    spec = _load(campaign)
    settings = spec.synth
    if settings is None:
        settings = SynthSettings()
        _say(f"{campaign}: no [synth] section: the reference rig with E*_0 = "
             f"{settings.modulus / 1e6:g} MPa and default instruments", quiet)
    if seed is not None:
        settings = replace(settings, seed=seed)
    files = sorted({t.file for t in spec.tests})
    existing = [str(f) for f in files if f.exists()]
    if existing and not overwrite:
        raise FitBadInput(f"{existing[0]}: exists ({len(existing)} of {len(files)} data files "
                          "do): use --overwrite to replace them")
    _say(f"{campaign}: simulating {len(spec.tests)} tests (seed {settings.seed})", quiet)
    try:
        measurements = synthesise_campaign(spec, settings)
    except RuntimeError as exc:
        raise FitFailed(f"{campaign}: {exc}") from None
    except ValueError as exc:  # a rig the model refuses, e.g. a preload beyond pull-off
        raise FitBadInput(f"{campaign}: [synth]: the rig is not valid: {exc}") from None
    header = (f"synthetic unloading tests written by vibrosweep synth {__version__} from "
              f"{campaign} (seed {settings.seed}): E*_0 = {settings.modulus / 1e6:g} MPa, "
              f"dgamma0 = {settings.work_of_adhesion * 1e3:g} mJ/m2, v0 = "
              f"{settings.v0 * 1e6:g} um/s, alpha = {settings.alpha:g}; {settings.frame_rate:g} "
              f"fps, pixel {settings.pixel_size * 1e6:g} um, load cell "
              f"{settings.force_resolution * 1e3:g} mN resolution, "
              f"{settings.force_noise * 1e3:g} mN noise")
    try:
        written = write_tests(spec, measurements, header)
    except (OSError, ValueError) as exc:
        raise FitBadInput(f"{campaign}: cannot write the data: {exc}") from None
    for t in spec.tests:
        m = measurements[t.id]
        click.echo(f"{t.id}: {t.rate * 1e6:g} um/s, {m.time.size} frames, detached "
                   f"{m.truth.t_detach:.4g} s after unloading started -> {t.file}")
    _say(f"wrote {len(written)} file(s)", quiet)


__all__ = ["fit", "synth", "FitBadInput", "FitFailed"]
