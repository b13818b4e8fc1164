"""Characterisation: calibrate Gent–Schultz and quasi-static JKR from a rig's unloading tests
(docs/model.md §5), and synthesise such tests from the model.

The layers, as in the rest of the package: :mod:`.fit` is pure numerics on arrays;
:mod:`.campaign` reads and checks campaign and data files; :mod:`.synth` solves the model and
writes synthetic data; :mod:`.report` turns a fit into a table, JSON, a run config and a plot.

Typical use::

    from vibrosweep.characterisation import load_campaign, calibrate
    campaign = load_campaign("configs/campaign/campaign.toml")
    result = calibrate(campaign)
    result.value("v0"), result.estimates["alpha"].ci
    result.bootstrap_replicates            # (converged resamples, 4) parameter sets [SI]

The fit file (``vibrosweep fit --write-ensemble``) and draws from it are
:mod:`vibrosweep.ensemble`; :func:`.report.ensemble_from_fit` makes its
:class:`~vibrosweep.ensemble.Ensemble` from a result without a file.
"""
from __future__ import annotations

from dataclasses import replace

from .campaign import (Campaign, CampaignError, FitSettings, SynthSettings, TestData, TestSpec,
                       campaign_fingerprint, campaign_from_dict, load_campaign,
                       read_campaign_data, read_test)
from .fit import (DataError, Estimate, FitError, FitResult, TestInput, crack_speed,
                  effective_work_of_adhesion, fit_campaign, fit_jkr, gent_schultz, jkr_force)


def fit_inputs(data) -> list[TestInput]:
    """:class:`TestInput` for :func:`fit_campaign` from read :class:`TestData`."""
    return [TestInput(id=d.spec.id, rate=d.spec.rate, time=d.time, radius=d.radius,
                      force=d.force, key=d.spec.key) for d in data]


def calibrate(campaign: Campaign, data=None, *, settings: FitSettings | None = None) -> FitResult:
    """Read a campaign's data (unless ``data``, a list of :class:`TestData`, is given) and fit
    it (docs/model.md §5; the steps are described in :mod:`vibrosweep.characterisation.fit`).

    Raises CampaignError for bad files or data that admit no fit (the message names the
    campaign file and the test), FitError when the fit does not converge.
    """
    s = settings or campaign.fit
    data = read_campaign_data(campaign) if data is None else data
    try:
        return fit_campaign(fit_inputs(data), campaign.radius, modulus=campaign.modulus,
                            work_of_adhesion=campaign.work_of_adhesion,
                            pixel_size=campaign.pixel_size, min_travel=s.min_travel,
                            max_speed_change=s.max_speed_change,
                            min_samples_per_test=s.min_samples_per_test,
                            speed_range=tuple(None if v is None else v * 1e-6
                                              for v in s.speed_range_um_per_s),
                            method=s.method, bootstrap=s.bootstrap, seed=s.seed,
                            max_evaluations=s.max_evaluations)
    except DataError as exc:
        raise CampaignError(f"{campaign.source}: {exc}") from None


def with_settings(campaign: Campaign, **changes) -> Campaign:
    """The campaign with some ``[fit]`` settings changed (e.g. bootstrap=0)."""
    return replace(campaign, fit=replace(campaign.fit, **changes))


__all__ = ["Campaign", "CampaignError", "DataError", "Estimate", "FitError", "FitResult",
           "FitSettings", "SynthSettings", "TestData", "TestInput", "TestSpec", "calibrate",
           "campaign_fingerprint", "campaign_from_dict", "crack_speed",
           "effective_work_of_adhesion", "fit_campaign",
           "fit_jkr", "gent_schultz", "jkr_force", "load_campaign", "read_campaign_data",
           "read_test", "fit_inputs", "with_settings"]
