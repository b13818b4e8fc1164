"""The grid of a run: its axes, the scene at each point, and which points share a result.

A config's ``[grid]`` is either a product of axes (one dimension per axis, in the config's
order) or an explicit list of points (one dimension ``point``, each key a coordinate on it).
An axis is any number key of ``[parameters]`` or ``[protocol]`` plus the vibration's amplitude
and frequency, in the config's units (``amplitude_um``, ``v0_um_per_s``, … in a physical
config; ``amplitude``, ``v0``, … in a dimensionless one).

Every point resolves to a :class:`Scene`: the dimensionless parameters, protocol and vibration
the solver runs (docs/model.md §2), and the scales that turn its results into SI units. The
parameters and protocol depend only on the non-vibration axes, so they are resolved once per
*combination* of those axes (:attr:`Grid.combos`), however many amplitudes and frequencies
the grid has.

Sharing: points whose scenes are identical are computed once. Two combinations with equal
parameters, protocol and scales share every point; without vibration (X̃_b = 0) the frequency
does not enter the model, so a model that says so (``shares_zero_amplitude``) computes the
amplitude-0 point of each combination once and copies it to the other frequencies.
:func:`representatives` gives, for every point, the flat index of the point whose result it
takes, in O(grid size) numpy work and memory (8 bytes per point).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .parameters import DimensionlessParameters, Protocol, RigParameters, Scales, Vibration

#: Name of the single dimension of a ``points`` grid.
POINT_DIM = "point"
#: ``Grid.kind`` values.
GRID_KINDS = ("product", "points")


@dataclass(frozen=True)
class GridAxis:
    """One swept key.

    key : the config key, also the name of its dimension (product grids) or coordinate
        (points grids): ``amplitude_um``, ``frequency_Hz``, ``v0_um_per_s``, ``k``, …
    section : where the key belongs: "vibration" (amplitude, frequency), "parameters" or
        "protocol".
    quantity : the dimensionless quantity it sets ("amplitude", "frequency", "v0", "k",
        "vibration_on", …); for a physical key without a dimensionless twin (``modulus_MPa``,
        ``radius_mm``, …) the key itself.
    values : the values as given, in the key's units (a points grid: one per point), as a
        read-only float64 array.
    units, long_name : for the file's coordinate variable.
    """

    key: str
    section: str
    quantity: str
    values: np.ndarray = field(repr=False)
    units: str
    long_name: str


@dataclass(frozen=True)
class Scene:
    """Everything one point of one model needs, dimensionless (docs/model.md §2–3).

    scales and rig are set for physical configs only (SI units).
    """

    params: DimensionlessParameters
    protocol: Protocol
    vibration: Vibration
    scales: Scales | None = None
    rig: RigParameters | None = None


@dataclass(frozen=True)
class Combo:
    """The resolved non-vibration part of the scenes of one combination of axis values."""

    params: DimensionlessParameters
    protocol: Protocol
    scales: Scales | None
    rig: RigParameters | None

    def key(self) -> tuple:
        """Equal for combinations whose scenes are identical at equal vibration."""
        return (self.params, self.protocol, self.scales)


@dataclass(frozen=True)
class Grid:
    """The points of a run.

    kind : "product" (one dimension per axis) or "points" (one dimension ``point``).
    axes : the swept keys; for a product grid in dimension order. Always includes the
        vibration's amplitude and frequency keys.
    combos : resolved parameters/protocol/scales, one per combination of the non-vibration
        axes (product grids, in C order of those axes) or one per point (points grids).
    amplitude, frequency : the dimensionless X̃_b and f̃ of every combination and vibration
        value: arrays of shape (n_combos, n_amplitude) and (n_combos, n_frequency) for a product
        grid, (n_points,) for a points grid.
    """

    kind: str
    axes: tuple[GridAxis, ...]
    combos: tuple[Combo, ...]
    amplitude: np.ndarray = field(repr=False)
    frequency: np.ndarray = field(repr=False)
    #: combination index -> index of the first combination with an identical key
    combo_source: np.ndarray = field(repr=False, default=None)

    # ------------------------------------------------------------------ shape
    @property
    def dims(self) -> tuple[str, ...]:
        return tuple(a.key for a in self.axes) if self.kind == "product" else (POINT_DIM,)

    @property
    def shape(self) -> tuple[int, ...]:
        if self.kind == "product":
            return tuple(len(a.values) for a in self.axes)
        return (len(self.axes[0].values),)

    @property
    def size(self) -> int:
        return int(math.prod(self.shape))

    def axis(self, quantity: str) -> GridAxis:
        """The axis that sets ``quantity`` ("amplitude", "frequency", "v0", …)."""
        for axis in self.axes:
            if axis.quantity == quantity:
                return axis
        raise KeyError(quantity)

    def position(self, quantity: str) -> int:
        """Dimension index of the axis of ``quantity`` (product grids)."""
        return [a.quantity for a in self.axes].index(quantity)

    @property
    def parameter_positions(self) -> tuple[int, ...]:
        """Dimension indices of the non-vibration axes (product grids)."""
        return tuple(k for k, a in enumerate(self.axes) if a.section != "vibration")

    # ------------------------------------------------------------------ points
    def index(self, flat: int) -> tuple[int, ...]:
        """The N-D index of the point with C-order flat index ``flat``."""
        return tuple(int(i) for i in np.unravel_index(int(flat), self.shape))

    def combo_of(self, flat: int) -> int:
        """Combination index of a point."""
        if self.kind == "points":
            return int(flat)
        index = self.index(flat)
        positions = self.parameter_positions
        if not positions:
            return 0
        return int(np.ravel_multi_index([index[p] for p in positions],
                                        [self.shape[p] for p in positions]))

    def vibration_indices(self, flat: int) -> tuple[int, int]:
        """(amplitude index, frequency index) of a point in :attr:`amplitude` /
        :attr:`frequency` (their second index; points grids: the point itself twice)."""
        if self.kind == "points":
            return int(flat), int(flat)
        index = self.index(flat)
        return index[self.position("amplitude")], index[self.position("frequency")]

    def scene(self, flat: int) -> Scene:
        """The scene of the point with flat index ``flat``."""
        c = self.combo_of(flat)
        combo = self.combos[c]
        ia, jf = self.vibration_indices(flat)
        if self.kind == "points":
            vibration = Vibration(float(self.amplitude[ia]), float(self.frequency[jf]))
        else:
            vibration = Vibration(float(self.amplitude[c, ia]), float(self.frequency[c, jf]))
        return Scene(combo.params, combo.protocol, vibration, combo.scales, combo.rig)

    def coordinates(self, flat: int) -> dict:
        """{key: value} of every axis at a point, in the config's units."""
        if self.kind == "points":
            return {a.key: float(a.values[flat]) for a in self.axes}
        index = self.index(flat)
        return {a.key: float(a.values[i]) for a, i in zip(self.axes, index)}


def representatives(grid: Grid, shares_zero_amplitude: bool) -> np.ndarray:
    """For every point (C-order flat index), the flat index of the point whose result it
    takes: itself, or an earlier point with an identical scene (see the module docstring).

    Returns an int64 array of ``grid.size``; ``rep[i] == i`` marks the points to compute.
    """
    n = grid.size
    if grid.kind == "points":
        return _point_representatives(grid, shares_zero_amplitude)
    shape = grid.shape
    index = list(np.unravel_index(np.arange(n, dtype=np.int64), shape))
    positions = grid.parameter_positions
    if positions and grid.combo_source is not None:
        combo = (np.ravel_multi_index([index[p] for p in positions],
                                      [shape[p] for p in positions])
                 if positions else np.zeros(n, np.int64))
        source = np.asarray(grid.combo_source, np.int64)[combo]
        moved = list(np.unravel_index(source, [shape[p] for p in positions]))
        for p, values in zip(positions, moved):
            index[p] = values
    else:
        combo = np.zeros(n, np.int64)
    if shares_zero_amplitude:
        a_pos, f_pos = grid.position("amplitude"), grid.position("frequency")
        zero = grid.amplitude[combo, index[a_pos]] == 0.0
        index[f_pos] = np.where(zero, 0, index[f_pos])
    return np.ravel_multi_index(index, shape).astype(np.int64)


def _point_representatives(grid: Grid, shares_zero_amplitude: bool) -> np.ndarray:
    first: dict = {}
    rep = np.empty(grid.size, np.int64)
    for p, combo in enumerate(grid.combos):
        amplitude = float(grid.amplitude[p])
        frequency = None if (amplitude == 0.0 and shares_zero_amplitude) else float(
            grid.frequency[p])
        rep[p] = first.setdefault((combo.key(), amplitude, frequency), p)
    return rep


def source_groups(rep: np.ndarray, todo: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sources, targets) of the copies among the points ``todo`` (bool mask): ``targets``
    are the points to fill, sorted by their source, ``sources`` their sources (aligned)."""
    targets = np.flatnonzero(todo & (rep != np.arange(rep.size)))
    order = np.argsort(rep[targets], kind="stable")
    targets = targets[order]
    return rep[targets], targets


def boxes(flat: np.ndarray, shape: Sequence[int]) -> list[tuple[tuple[slice, ...], np.ndarray]]:
    """Split the points ``flat`` (sorted flat indices) into hyper-rectangles they fill
    completely: [(box as slices, the flat indices in it)], so that a constant value can be
    written to each with one slab assignment. Points that form no larger box come alone."""
    out = []
    if flat.size == 0:
        return out
    index = np.unravel_index(flat, shape)
    lo = [int(i.min()) for i in index]
    hi = [int(i.max()) + 1 for i in index]
    volume = math.prod(h - low for h, low in zip(hi, lo))
    if volume == flat.size:  # distinct points filling their bounding box
        out.append((tuple(slice(a, b) for a, b in zip(lo, hi)), flat))
        return out
    # split along the dimension of largest extent and recurse
    extent = [h - low for h, low in zip(hi, lo)]
    d = int(np.argmax(extent))
    middle = lo[d] + extent[d] // 2
    left = index[d] < middle
    out.extend(boxes(flat[left], shape))
    out.extend(boxes(flat[~left], shape))
    return out
