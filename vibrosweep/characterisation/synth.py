"""Synthetic characterisation tests from the model itself (docs/model.md §3 and §5).

A test is the full model without vibration: the rig of docs/model.md §1 with the quasi-static
(relaxed) modulus E*_0 (the dwell at the preload relaxes the substrate), at rest on the JKR curve
at the preload, then the spring's upper end moves up at the test's rate until the sphere
detaches. Two stages, so that noise can be drawn many times from one solve:

1. :func:`simulate_unloading` solves the model (deterministic; the expensive part) and keeps
   its raw history in physical units;
2. :func:`measure` samples it like the rig's instruments: frames at ``frame_rate`` with a
   random clock phase, a dwell at rest before unloading and a stretch after detachment, the
   camera's radius with edge jitter and pixel quantisation, the load cell with Gaussian noise
   and its resolution.

The load cell reads the spring reaction F_k = k (x − x_k) (docs/model.md §3), not the contact
force F_c that docs/model.md §5 puts into the JKR relations. They differ by the sphere's inertia and
damping, m x'' + c x' (small against the rig's 1 mN resolution up to pull-off except in the
ringing right after the fastest tests start; docs/measurements.md). The fit, like a lab,
takes the load cell for F_c. After detachment the sphere rings freely on the spring
(F_c = 0), integrated exactly; the camera sees no contact (radius 0).

Integration: the implicit Rosenbrock method at rtol 1e-8 (quasi-static unloading is stiff for an
explicit method: its step is held by the contact resonance, not by accuracy; the Rosenbrock
pair takes far fewer steps for the same detachment time, docs/measurements.md). Between
accepted steps the radius and position are cubic Hermite interpolants with the exact
derivatives (ã' from the Gent–Schultz law, x̃' from the state).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from ..parameters import Protocol, RigParameters, Vibration, to_dimensionless
from ..physics import contact_force, crack_growth_rate, initial_state, work_of_adhesion_ratio
from ..solvers import HistoryOptions, SolverOptions, solve
from ..status import Status
from .campaign import UNITS, Campaign, SynthSettings, TestSpec

#: Solver settings of a synthetic test (see the module docstring).
SYNTH_SOLVER = SolverOptions(method="rosenbrock", rtol=1e-8, atol=1e-10, error_estimate=False,
                             max_wall_seconds=300.0)
SYNTH_HISTORY = HistoryOptions(histories="raw", raw_stride=1, raw_max_samples=4_000_000)


def synth_rig(settings: SynthSettings, sphere_radius: float, rate: float) -> RigParameters:
    """The physical rig of a synthetic test: the settings' values, E*_0 as the modulus,
    the campaign's sphere radius [m] and the unloading rate [m/s] (> 0, moving up)."""
    return RigParameters(radius=sphere_radius, natural_frequency=settings.natural_frequency,
                         damping_ratio=settings.damping_ratio, stiffness=settings.stiffness,
                         modulus=settings.modulus, work_of_adhesion=settings.work_of_adhesion,
                         v0=settings.v0, alpha=settings.alpha, preload=settings.preload,
                         rate=-abs(rate))


@dataclass(frozen=True)
class ModelTest:
    """A solved unloading test in physical units, time from the start of unloading.

    Attributes
    ----------
    rig : RigParameters
    time : ndarray  [s]                       accepted steps, from 0 to detachment
    radius, radius_rate : ndarray  [m], [m/s]  a and da/dt
    position, velocity : ndarray  [m], [m/s]   x (downward) and dx/dt
    spring_force : ndarray  [N]                load cell, F_k, + tensile
    contact_force : ndarray  [N]               F_c, + adhesive
    t_detach : float  [s]
    """

    rig: RigParameters
    time: np.ndarray
    radius: np.ndarray
    radius_rate: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    spring_force: np.ndarray
    contact_force: np.ndarray
    t_detach: float

    @property
    def spring_top_rate(self) -> float:
        """dx_k/dt [m/s] (negative: up)."""
        return self.rig.rate

    def spring_force_at(self, t) -> np.ndarray:
        """Load-cell force F_k(t) [N] for 0 ≤ t ≤ t_detach (Hermite interpolation of x)."""
        x = CubicHermiteSpline(self.time, self.position, self.velocity)(t)
        x0 = self.position[0]
        return self.rig.stiffness * ((x - x0) - self.rig.rate * np.asarray(t)) \
            + self.spring_force[0]

    def radius_at(self, t) -> np.ndarray:
        """Contact radius a(t) [m] for 0 ≤ t ≤ t_detach (Hermite interpolation)."""
        return np.maximum(CubicHermiteSpline(self.time, self.radius, self.radius_rate)(t), 0.0)


def simulate_unloading(rig: RigParameters) -> ModelTest:
    """Solve one unloading test (no vibration) of ``rig`` from rest at its preload to detachment.

    Raises RuntimeError if the solve does not end in detachment (that would be a bug or an
    impossible rig, not a property of the data).
    """
    params, scales = to_dimensionless(rig)
    protocol = Protocol(vibration_on=0.0, unloading_start=0.0)
    result = solve(params, protocol, Vibration(0.0, 1.0), SYNTH_SOLVER, SYNTH_HISTORY)
    if result.status != Status.DETACHED:
        raise RuntimeError(f"synthetic test at {abs(rig.rate) * 1e6:g} um/s did not detach: "
                           f"{result.message}")
    h = result.history
    t, x, v, a = h["time"], h["position"], h["velocity"], h["radius"]
    fk = h["spring_force"]
    if t[0] > 0:  # prepend the rest state
        init = initial_state(params)
        t = np.concatenate([[0.0], t])
        x = np.concatenate([[init.indentation], x])
        v = np.concatenate([[0.0], v])
        a = np.concatenate([[init.radius], a])
        fk = np.concatenate([[params.preload], fk])
    keep = np.concatenate([[True], np.diff(t) > 0])
    t, x, v, a, fk = t[keep], x[keep], v[keep], a[keep], fk[keep]
    g = work_of_adhesion_ratio(a, x)
    adot = crack_growth_rate(g, params.v0, params.alpha)
    wn = rig.natural_frequency
    return ModelTest(rig=rig, time=t / wn, radius=a * scales.radius,
                     radius_rate=adot * scales.radius * wn, position=x * scales.indentation,
                     velocity=v * scales.indentation * wn, spring_force=fk * scales.force,
                     contact_force=contact_force(a, x) * scales.force,
                     t_detach=float(t[-1] / wn))


def free_ringing(test: ModelTest, t) -> np.ndarray:
    """Load-cell force [N] after detachment, at times t ≥ t_detach: the free sphere rings on
    the spring (F_c = 0) while the spring's top keeps moving at the rate r. With the load cell
    u = F_k = k (x − x_k) + (4/3) F_r (zero for the sphere hanging at rest), the equation of
    motion (docs/model.md §3 with F_c = 0) is u'' + 2ζω u' + ω² u = −2ζω k r, solved exactly from u
    and u' = k (x' − r) at detachment.
    """
    rig = test.rig
    w, z, k, r = rig.natural_frequency, rig.damping_ratio, rig.stiffness, rig.rate
    u0 = float(test.spring_force[-1])
    du0 = k * (float(test.velocity[-1]) - r)
    up = -2.0 * z * k * r / w  # particular solution
    s = np.asarray(t, dtype=float) - test.t_detach
    c1 = u0 - up
    if z < 1:
        wd = w * math.sqrt(1 - z * z)
        c2 = (du0 + z * w * c1) / wd
        return up + np.exp(-z * w * s) * (c1 * np.cos(wd * s) + c2 * np.sin(wd * s))
    if z == 1:
        return up + (c1 + (du0 + w * c1) * s) * np.exp(-w * s)
    l1, l2 = -w * (z - math.sqrt(z * z - 1)), -w * (z + math.sqrt(z * z - 1))
    b = (du0 - l1 * c1) / (l2 - l1)
    return up + (c1 - b) * np.exp(l1 * s) + b * np.exp(l2 * s)


@dataclass(frozen=True)
class Measurement:
    """A synthetic test as the instruments record it (SI units, F_c convention: + adhesive).

    time [s] from the start of the recording; radius [m]; force [N]; displacement [m]
    (the stage's travel since unloading started, upward positive); t_unload [s] when
    unloading started; truth: the model test.
    """

    time: np.ndarray
    radius: np.ndarray
    force: np.ndarray
    displacement: np.ndarray
    t_unload: float
    truth: ModelTest


def measure(test: ModelTest, settings: SynthSettings, rng: np.random.Generator) -> Measurement:
    """Sample a solved test like the rig: frames every 1/frame_rate with a uniformly random
    clock phase, ``dwell`` seconds at rest before unloading, ``after`` seconds after detachment;
    radius + N(0, radius_noise pixels) quantised to the pixel (no contact: 0); load cell
    F_k + N(0, force_noise) quantised to force_resolution."""
    dt = 1.0 / settings.frame_rate
    phase = rng.uniform(0.0, dt)
    start = -settings.dwell + phase
    n = int(math.floor((test.t_detach + settings.after - start) / dt)) + 1
    t = start + dt * np.arange(n)
    radius = np.zeros(n)
    force = np.zeros(n)
    before = t < 0
    during = (t >= 0) & (t <= test.t_detach)
    after = t > test.t_detach
    radius[before] = test.radius[0]
    force[before] = test.spring_force[0]
    radius[during] = test.radius_at(t[during])
    force[during] = test.spring_force_at(t[during])
    force[after] = free_ringing(test, t[after])
    contact = radius > 0
    pixel = settings.pixel_size
    if pixel > 0 and settings.radius_noise > 0:
        radius[contact] += rng.normal(0.0, settings.radius_noise * pixel, contact.sum())
    if pixel > 0:
        radius = np.round(radius / pixel) * pixel
    radius = np.where(contact, np.maximum(radius, 0.0), 0.0)
    if settings.force_noise > 0:
        force = force + rng.normal(0.0, settings.force_noise, n)
    if settings.force_resolution > 0:
        force = np.round(force / settings.force_resolution) * settings.force_resolution
    displacement = abs(test.rig.rate) * np.maximum(t, 0.0)
    return Measurement(time=t - start, radius=radius, force=force,
                       displacement=displacement, t_unload=-start, truth=test)


# ---------------------------------------------------------------------------- files
def _columns_in_file_units(spec: TestSpec, m: Measurement, pixel_size: float | None) -> dict:
    """Column name -> values in the units and force sign the test's layout declares."""
    layout = spec.layout
    factor = {role: UNITS[role][layout.units[role]] for role in ("time", "radius", "force",
                                                                 "displacement")}
    if layout.units["radius"] == "px":
        factor["radius"] = pixel_size
    force = -m.force if layout.force_sign == "compressive_positive" else m.force
    out = {layout.columns["time"]: m.time / factor["time"],
           layout.columns["radius"]: m.radius / factor["radius"],
           layout.columns["force"]: force / factor["force"]}
    if "displacement" in layout.columns:
        out[layout.columns["displacement"]] = m.displacement / factor["displacement"]
    return out


def _fmt(values: np.ndarray) -> list[str]:
    return [f"{v:.9g}" for v in values]


def write_tests(campaign: Campaign, measurements: dict[str, Measurement],
                header: str = "") -> list[Path]:
    """Write the measurements (by test id) to the data files the campaign names, in each
    test's columns, units and force sign. Tests sharing a CSV file share it through the
    test-id column; tests sharing an HDF5 file use their groups. Returns the files written."""
    import h5py

    by_file: dict[Path, list[TestSpec]] = {}
    for spec in campaign.tests:
        by_file.setdefault(spec.file, []).append(spec)
    written = []
    for path, specs in by_file.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.suffix.lower() == ".csv":
            names = None
            lines = [f"# {line}" for line in header.splitlines()] if header else []
            for spec in specs:
                cols = _columns_in_file_units(spec, measurements[spec.id], campaign.pixel_size)
                if "test_id" in spec.layout.columns:
                    n = len(next(iter(cols.values())))
                    cols = {spec.layout.columns["test_id"]: np.array([spec.select] * n),
                            **cols}
                elif len(specs) > 1:
                    raise ValueError(f"{path}: {len(specs)} tests share the file: give them a "
                                     "test-id column (columns.test_id)")
                if names is None:
                    names = list(cols)
                    lines.append(",".join(names))
                elif list(cols) != names:
                    raise ValueError(f"{path}: tests sharing a CSV file need the same columns")
                formatted = [(list(map(str, v)) if v.dtype.kind in "UO" else _fmt(v))
                             for v in cols.values()]
                lines.extend(",".join(row) for row in zip(*formatted))
            path.write_text("\n".join(lines) + "\n", encoding="utf-8")
        else:
            with h5py.File(path, "w") as f:
                if header:
                    f.attrs["description"] = header
                for spec in specs:
                    group = f.require_group(spec.group)
                    group.attrs["rate_um_per_s"] = spec.rate * 1e6
                    cols = _columns_in_file_units(spec, measurements[spec.id],
                                                  campaign.pixel_size)
                    roles = {v: k for k, v in spec.layout.columns.items()}
                    for name, values in cols.items():
                        ds = group.create_dataset(name, data=values)
                        ds.attrs["units"] = spec.layout.units[roles[name]]
        written.append(path)
    return written


def synthesise_campaign(campaign: Campaign, settings: SynthSettings | None = None,
                        cache: dict | None = None) -> dict[str, Measurement]:
    """Simulate and measure every test of a campaign (settings: the campaign's [synth]
    section by default). ``cache`` (RigParameters -> ModelTest) reuses solves across calls, so many
    noise seeds cost one solve per rate. The seed drives one numpy Generator over the tests in
    campaign order."""
    settings = settings or campaign.synth or SynthSettings()
    rng = np.random.default_rng(settings.seed)
    cache = {} if cache is None else cache
    out = {}
    for spec in campaign.tests:
        rig = synth_rig(settings, campaign.radius, spec.rate)
        if rig not in cache:
            cache[rig] = simulate_unloading(rig)
        out[spec.id] = measure(cache[rig], settings, rng)
    return out


def truth_of(settings: SynthSettings) -> dict:
    """The parameters a fit should recover from a synthetic campaign [SI]."""
    return {"modulus": settings.modulus, "work_of_adhesion": settings.work_of_adhesion,
            "v0": settings.v0, "alpha": settings.alpha}


__all__ = ["simulate_unloading", "measure", "synthesise_campaign", "write_tests", "synth_rig",
           "ModelTest", "Measurement", "free_ringing", "truth_of", "SYNTH_SOLVER"]
