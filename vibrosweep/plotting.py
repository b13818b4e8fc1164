"""Figures of a result file: what ``vibrosweep plot`` draws.

Each figure function takes a :class:`ResultData` (read with :func:`load_result`) and returns a
``matplotlib.figure.Figure``; a file that lacks what a figure needs raises :class:`MissingData`
with a one-line reason. Figures are built without pyplot (no global state, no GUI backend:
``Figure.savefig`` renders PNG with Agg), and matplotlib is imported only when a figure is
made, so the rest of vibrosweep works without it (``pip install 'vibrosweep[plot]'``).

Axis labels are ``long_name [units]`` from the file's attributes. When the run was physical
(``units_of_config = "physical"`` with the ``scale_*`` attributes), the axes are the physical
coordinates (``amplitude_um``, ``frequency_Hz``, ``pull_off_N``) and the histories are
converted with the stored scales: radius × a_r in mm, force × π R Δγ0 in N, time × 1/ω_n in s.
Units stored as ``um`` are written ``µm``.

Files of format version 1 (axes ``amplitude``, ``frequency``) and 2 (one dimension per swept
key, ``format_version``/``axes``/``grid_kind`` attributes) are read. An N-D file is drawn as
one amplitude × frequency slice: :func:`load_result`'s ``select`` fixes the other axes (first
value by default, with a note); the amplitude and frequency axes are the dimensions whose
``quantity`` attribute says so. A ``points`` file (an adaptive map's too) gets ``pull_off``
and a ``map`` drawn from the Delaunay triangulation of its points (:func:`triangulated_map`).

Figure kinds (:data:`FIGURES`):

- ``map``          enhancement over amplitude × frequency (one cell per point, log colour
                   scale, values written in the cells) with the linear contact resonance
                   f_nc = sqrt(k_c(ā)/k) marked over it;
- ``pull_off``     pull-off vs amplitude, one curve per frequency, measured points overlaid;
- ``radius_force`` mean contact radius vs mean spring force through the test, with the raw
                   oscillating trace when the file has raw histories, JKR and Hertz curves;
- ``history``      ā(t) and F̄_k(t) with vibration on, unloading start and pull-off marked;
- ``resonance``    of a preload study: the steady amplitudes δ̃_A/X̃_b and ã_A/ā vs frequency,
                   one curve per amplitude, beside the linear estimates.

Companion models stored in the file's groups (``[model] kind`` lists) appear in ``pull_off``
as further lines per frequency, one line style per model.
"""
from __future__ import annotations

import csv
import difflib
import math
import re
import textwrap
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np

from . import companion
from .parameters import JKR_PULL_OFF
from .status import Status
from .store import HISTORIES, StoreCorrupt, read_summary

#: Figure kinds, in the order the command draws them.
KINDS = ("map", "pull_off", "radius_force", "history", "resonance", "band", "band_width")
#: The kinds of an ensemble run (vibrosweep.ensemble_plots), drawn by default when the file
#: has the quantiles over its samples.
ENSEMBLE_KINDS = ("band", "band_width")
#: Line styles of the models in ``pull_off`` (the file's root model is solid).
MODEL_STYLES = {"full": "-", "high_frequency": "--", "shui2020": ":"}
#: Line style of Shui et al.'s large-amplitude estimate in ``pull_off``.
ESTIMATE_STYLE = "-."
#: At most this many frequencies get a curve in ``pull_off`` (evenly spread over the grid).
MAX_CURVES = 6

#: Histories drawn at most per figure (spread over the grid); the command notes the rest.
MAX_HISTORIES = 6

INSTALL_HINT = "pip install 'vibrosweep[plot]'"


class MissingData(Exception):
    """The file lacks what a figure needs (one line: what is missing and how to get it)."""


class PlotInputError(Exception):
    """A result file or measured-data file that cannot be read (one line)."""


class MatplotlibMissing(ImportError):
    """matplotlib is not installed."""


def require_matplotlib():
    """Import matplotlib (lazily); :class:`MatplotlibMissing` names the extra to install."""
    try:
        import matplotlib
        import matplotlib.figure  # noqa: F401  (what the figures are built from)
    except ImportError as exc:
        raise MatplotlibMissing(f"plotting needs matplotlib ({exc}): {INSTALL_HINT}") from None
    return matplotlib


def _new_figure(**kwargs):
    require_matplotlib()
    from matplotlib.figure import Figure
    return Figure(**kwargs)


# ============================================================================ reading the file
#: Format versions this reader knows (version 1 files have no ``format_version`` attribute).
FORMAT_VERSIONS = (1, 2)
#: Keys whose value at a selection replaces the file's ``dimensionless_<key>`` attribute.
DIMENSIONLESS_KEYS = ("k", "zeta", "v0", "alpha", "preload", "rate", "vibration_on",
                      "unloading_start", "t_end")


def unit_text(units: str) -> str:
    """Units as a figure writes them: ``um`` → ``µm`` (files keep the UDUNITS spelling)."""
    return re.sub(r"(?<![A-Za-z])um(?![A-Za-z])", "µm", units)


@dataclass(frozen=True)
class Quantity:
    """An array with the ``units`` and ``long_name`` of the file (or of a conversion), and the
    names of the dimensions it lies over (``()`` for a scalar or when unknown)."""

    values: np.ndarray
    units: str
    long_name: str
    dims: tuple = ()

    @property
    def label(self) -> str:
        """``long_name [units]``, as xarray labels plots (with ``µm`` for ``um``)."""
        return f"{self.long_name} [{unit_text(self.units)}]"

    @property
    def unit_suffix(self) -> str:
        """``" µm"`` to write after a value; ``""`` when dimensionless."""
        return "" if self.units == "1" else f" {unit_text(self.units)}"

    def scaled(self, factor: float, units: str) -> "Quantity":
        return Quantity(np.asarray(self.values, dtype=float) * factor, units, self.long_name,
                        self.dims)


def _text(value) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def _quantity(dset, dims=()) -> Quantity:
    return Quantity(dset[()], _text(dset.attrs.get("units", "1")),
                    _text(dset.attrs.get("long_name", dset.name.lstrip("/"))), tuple(dims))


def _dims_of(dset) -> tuple | None:
    """A dataset's dimension names from its attached dimension scales (a scale is its own
    dimension); None when a dimension has no scale attached."""
    if dset.ndim == 0:
        return ()
    if dset.ndim == 1 and h5py.h5ds.is_scale(dset.id):
        return (dset.name.rsplit("/", 1)[-1],)
    dims = []
    for k in range(dset.ndim):
        scales = dset.dims[k]
        if len(scales) == 0:
            return None
        dims.append(scales[0].name.rsplit("/", 1)[-1])
    return tuple(dims)


def _grid_variables(node, sizes: dict) -> dict:
    """{name: Quantity} of the datasets of a group that lie on the grid (``sizes``: dimension
    name -> length, in the file's order). A dataset without scales counts as over every axis
    when its shape is the grid's."""
    out = {}
    for name, obj in node.items():
        if not isinstance(obj, h5py.Dataset):
            continue
        dims = _dims_of(obj)
        if dims is None and obj.shape == tuple(sizes.values()):
            dims = tuple(sizes)
        if dims is None or any(sizes.get(d) != n for d, n in zip(dims, obj.shape)):
            continue
        out[name] = _quantity(obj, dims)
    return out


def _history_index(attrs, dims) -> tuple | None:
    """A history group's grid index, read from its ``{dim}_index`` attributes (the group's
    name is not parsed: ``a{i:03d}_f{j:03d}`` grows past three digits); None when one lacks."""
    try:
        return tuple(int(attrs[f"{dim}_index"]) for dim in dims)
    except (KeyError, TypeError, ValueError):
        return None


@dataclass
class ResultData:
    """What a result file holds, read once, as the 2-D slice amplitude × frequency that the
    figures draw (:func:`load_result` picks it); histories are read when asked for.

    ``variables`` are over (amplitude, frequency) in that order (1-D for coordinates of one
    of them, scalars for coordinates of the fixed axes); for a ``points`` grid they are 1-D
    over the points. ``selection`` holds the value chosen for every other axis of the file.
    """

    path: Path
    attrs: dict
    variables: dict  # name -> Quantity (2-D over amplitude × frequency, and the axes)
    histories: dict  # (i, j) -> group name under /histories
    history_mode: str | None  # "averaged", "raw" or None
    models: dict = field(default_factory=dict)  # group name -> {name: Quantity} (companions)
    selection: dict = field(default_factory=dict)  # other axis -> (index, value, its Quantity)
    notes: list = field(default_factory=list)  # what was chosen for the user (stderr notes)
    axes: tuple = ("amplitude", "frequency")  # the file's axes (config keys), in order
    grid_kind: str = "product"
    _cache: dict = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------------ units
    @property
    def physical(self) -> bool:
        """The run was configured in physical units and the file has the scales."""
        return (self.attrs.get("units_of_config") == "physical"
                and all(f"scale_{s}" in self.attrs for s in ("radius_m", "force_N", "time_s"))
                and "amplitude_um" in self.variables and "frequency_Hz" in self.variables)

    def attr(self, name: str, default=math.nan) -> float:
        return float(self.attrs.get(name, default))

    @property
    def amplitude_name(self) -> str:
        """The variable of the amplitude axis as drawn (``amplitude_um`` when physical)."""
        return "amplitude_um" if self.physical else "amplitude"

    @property
    def frequency_name(self) -> str:
        return "frequency_Hz" if self.physical else "frequency"

    @property
    def amplitude(self) -> Quantity:
        return self.variables[self.amplitude_name]

    @property
    def frequency(self) -> Quantity:
        return self.variables[self.frequency_name]

    @property
    def model(self) -> str:
        """The model stored at the file's root ("full" for files without the attribute)."""
        return str(self.attrs.get("model_kind", "full"))

    @property
    def pull_off(self) -> Quantity:
        return self.model_pull_off(self.variables)

    @property
    def selection_text(self) -> str:
        """``v0_um_per_s = 44.5, preload_mN = -250``: the fixed axes, for figure titles."""
        return ", ".join(f"{name} = {value:.4g}" for name, (_, value) in self.selection.items())

    def title(self, text: str) -> str:
        """A figure title with the fixed axes (if any) on a line of its own."""
        return text + (f"\n{_wrap(self.selection_text, 80)}" if self.selection else "")

    def model_pull_off(self, variables: dict) -> Quantity:
        """The pull-off of a model's variables, physical when the run was."""
        if self.physical and "pull_off_N" in variables:
            return variables["pull_off_N"]
        if "pull_off" not in variables:
            raise MissingData(f"the {self.model} results have no pull-off "
                              f"(study {self.attrs.get('study_kind', 'pull_off_map')})")
        return variables["pull_off"]

    def frequency_to_axis(self, dimensionless):
        """Dimensionless f̃ → the frequency axis's units (Hz: f̃ ω_n / 2π)."""
        f = np.asarray(dimensionless, dtype=float)
        return f / (2 * math.pi * self.attr("scale_time_s")) if self.physical else f

    @property
    def force_scale(self) -> tuple[float, str]:
        return (self.attr("scale_force_N"), "N") if self.physical else (1.0, "1")

    @property
    def radius_scale(self) -> tuple[float, str]:
        return (self.attr("scale_radius_m") * 1e3, "mm") if self.physical else (1.0, "1")

    @property
    def time_scale(self) -> tuple[float, str]:
        return (self.attr("scale_time_s"), "s") if self.physical else (1.0, "1")

    # ------------------------------------------------------------------ contents
    def require_product(self, kind: str) -> None:
        """MissingData for a figure that needs an amplitude × frequency product grid."""
        if self.grid_kind != "product":
            raise MissingData("drawn on a product grid (amplitude x frequency) only; this "
                              f"file is a list of {self.variables['status'].values.size} "
                              "points (grid_kind = points): only pull_off and map are drawn for it")

    def status(self) -> np.ndarray:
        return np.asarray(self.variables["status"].values, dtype=int)

    def point_label(self, i: int, j: int) -> str:
        a, f = self.amplitude, self.frequency
        if a.values[i] == 0:
            return "X = 0 (no vibration)"
        return f"X = {a.values[i]:.4g}{a.unit_suffix}, f = {f.values[j]:.4g}{f.unit_suffix}"

    def history(self, i: int, j: int) -> dict:
        """The history columns of point (i, j) as Quantities (read on first use)."""
        if (i, j) not in self._cache:
            with _open(self.path) as file:
                group = file[f"{HISTORIES}/{self.histories[(i, j)]}"]
                self._cache[(i, j)] = {name: _quantity(group[name]) for name in group
                                       if name != "sample" and isinstance(group[name],
                                                                          h5py.Dataset)}
        return self._cache[(i, j)]

    def history_points(self, limit: int = MAX_HISTORIES) -> list[tuple[int, int]]:
        """Up to ``limit`` points with histories that show the range of outcomes: the first
        one without vibration (the baseline), then points at evenly spaced ranks of the
        pull-off (smallest to largest; points without a pull-off last)."""
        keys = sorted(self.histories)
        if len(keys) <= limit:
            return keys
        amplitude = np.asarray(self.variables["amplitude"].values, float)
        baseline = [key for key in keys if amplitude[key[0]] == 0][:1]
        others = [key for key in keys if key not in baseline]
        pull = np.asarray(self.variables["pull_off"].values, float)
        others.sort(key=lambda key: (not math.isfinite(pull[key]), pull[key]
                                     if math.isfinite(pull[key]) else 0.0, key))
        n = limit - len(baseline)
        pick = np.unique(np.round(np.linspace(0, len(others) - 1, n)).astype(int))
        return sorted(baseline + [others[k] for k in pick])


def _open(path: Path) -> h5py.File:
    try:
        return h5py.File(path, "r", locking="best-effort")
    except ValueError:  # HDF5 older than 1.12.1
        return h5py.File(path, "r")


@dataclass(frozen=True)
class _FileGrid:
    """The grid of a file as stored: every dimension (name -> its coordinate), in order."""

    axes: dict  # dimension name -> Quantity (1-D)
    quantity: dict  # dimension name -> the dimensionless name it stands for
    kind: str  # "product" or "points"
    keys: tuple = ()  # the config keys of the axes (format 2; of a points grid: its columns)

    def axis_of(self, quantity: str) -> str | None:
        return next((name for name, q in self.quantity.items() if q == quantity), None)


def _read_grid(file, path: Path, attrs: dict) -> _FileGrid:
    version = attrs.get("format_version", 1)
    try:
        version = int(version)
    except (TypeError, ValueError):
        version = None
    if version not in FORMAT_VERSIONS:
        raise PlotInputError(f"{path}: format_version = {attrs.get('format_version')!r}: this "
                             f"vibrosweep reads versions {', '.join(map(str, FORMAT_VERSIONS))} "
                             "(a newer vibrosweep wrote it: upgrade)")
    keys = ()
    if version == 1:
        names, kind = ("amplitude", "frequency"), "product"
    else:
        keys = tuple(str(attrs.get("axes", "")).split())
        kind = str(attrs.get("grid_kind", "product"))
        if not keys or kind not in ("product", "points"):
            raise PlotInputError(f"{path}: format_version 2 without a valid 'axes' and "
                                 f"'grid_kind' (axes = {attrs.get('axes')!r}, grid_kind = "
                                 f"{attrs.get('grid_kind')!r}); not a vibrosweep result file")
        # a list of points has the one dimension 'point'; its keys are coordinates on it
        names = ("point",) if kind == "points" else keys
    axes, quantity = {}, {}
    for name in names:
        dset = file.get(name)
        if not isinstance(dset, h5py.Dataset) or dset.ndim != 1:
            raise PlotInputError(f"{path}: has no 1-D coordinate {name!r} for its axis {name!r}; "
                                 "not a vibrosweep result file")
        axes[name] = _quantity(dset, (name,))
        quantity[name] = _text(dset.attrs.get("quantity", name))
    return _FileGrid(axes, quantity, kind, keys)


def load_result(path, select=None) -> ResultData:
    """Read a vibrosweep result file (HDF5, format version 1 or 2) for plotting.

    A file with more axes than amplitude and frequency (an N-D sweep) is read as one
    amplitude × frequency slice: ``select`` maps other axes (dimension names, e.g.
    ``{"v0_um_per_s": 44.5}``) to a value, the nearest on the grid is taken; an axis not in
    ``select`` takes its first value. What was chosen is in ``ResultData.selection`` (and in
    every figure's title) and, for axes not selected, one line each in ``ResultData.notes``.
    :class:`PlotInputError` when the file is missing, not a vibrosweep result file, or
    ``select`` names no axis of it (:class:`SelectionError`)."""
    path = Path(path)
    try:
        read_summary(path)  # the same checks and messages as `vibrosweep info`
    except StoreCorrupt as exc:
        raise PlotInputError(str(exc)) from None
    try:
        with _open(path) as file:
            attrs = {k: (v.decode() if isinstance(v, bytes) else
                         v.item() if isinstance(v, np.generic) or (
                             isinstance(v, np.ndarray) and v.ndim == 0) else v)
                     for k, v in file.attrs.items()}
            grid = _read_grid(file, path, attrs)
            sizes = {name: axis.values.size for name, axis in grid.axes.items()}
            variables = _grid_variables(file, sizes)
            histories, modes = {}, {}
            group = file.get(HISTORIES)
            if isinstance(group, h5py.Group):
                for name, sub in group.items():
                    index = _history_index(sub.attrs, tuple(sizes))
                    if index is None or not isinstance(sub, h5py.Group):
                        continue
                    histories[index] = name
                    modes[index] = "raw" if "radius" in sub else "averaged"
            models = {name: _grid_variables(sub, sizes) for name, sub in file.items()
                      if isinstance(sub, h5py.Group) and "model_kind" in sub.attrs
                      and "status" in sub}
    except OSError as exc:
        raise PlotInputError(f"{path}: cannot be read ({exc})") from None
    if "status" not in variables:
        raise PlotInputError(f"{path}: has no 'status' over its axes; not a vibrosweep "
                             "result file")
    if grid.kind == "points":
        return _points_result(path, attrs, grid, variables, models, select)
    return _slice(path, attrs, grid, variables, histories, modes, models, select or {})


class SelectionError(PlotInputError):
    """``select`` names something that is not an axis to choose a value of (one line)."""


def _slice(path, attrs, grid, variables, histories, modes, models, select) -> ResultData:
    amp, freq = grid.axis_of("amplitude"), grid.axis_of("frequency")
    if amp is None or freq is None:
        raise PlotInputError(f"{path}: the figures need an amplitude and a frequency axis; the "
                             f"file's axes are {' '.join(grid.axes)}")
    others = [name for name in grid.axes if name not in (amp, freq)]
    for key in select:
        if key not in others:
            raise SelectionError(_selection_error(path, key, grid, amp, freq, others))
    chosen, notes = {}, []
    for name in others:
        values = np.asarray(grid.axes[name].values, float)
        if name in select:
            want = float(select[name])
            index = int(np.argmin(np.abs(values - want)))
            if not math.isclose(values[index], want, rel_tol=1e-9, abs_tol=1e-12):
                notes.append(f"note: {name} = {want:.6g} is not on the grid; plotting the "
                             f"nearest, {name} = {values[index]:.6g}")
        else:
            index = 0
            if values.size > 1:
                notes.append(f"note: {name} has {values.size} values; plotting {name} = "
                             f"{values[0]:.6g} (choose with --select {name}=VALUE)")
        chosen[name] = (index, float(values[index]))

    def cut(q: Quantity) -> Quantity:
        index = tuple(chosen[d][0] if d in chosen else slice(None) for d in q.dims)
        values = np.asarray(q.values)[index] if q.dims else np.asarray(q.values)
        kept = [d for d in q.dims if d not in chosen]
        order = sorted(range(len(kept)), key=lambda k: (amp, freq).index(kept[k]))
        return Quantity(np.transpose(values, order) if len(kept) > 1 else values, q.units,
                        q.long_name, tuple(kept[k] for k in order))

    def cut_all(group: dict) -> dict:
        return {name: cut(q) for name, q in group.items()}

    sliced = cut_all(variables)
    attrs = dict(attrs)
    # the scenes' constants at the selection: dimensionless values and scales swept with an
    # axis become scalars here and replace the file's attributes of the same meaning
    for name, q in sliced.items():
        values = np.asarray(q.values, float) if q.values.dtype.kind in "iuf" else None
        if values is None or values.size == 0:
            continue
        constant = values.ndim == 0 or bool(np.all(values == values.flat[0]))
        if name in DIMENSIONLESS_KEYS and values.ndim == 0:
            attrs[f"dimensionless_{name}"] = float(values)
        elif name.startswith("scale_") and constant:
            attrs[name] = float(values.flat[0])
    dims = tuple(grid.axes)
    positions = [dims.index(amp), dims.index(freq)]
    kept_histories, kept_modes = {}, set()
    for index, name in histories.items():
        if all(index[dims.index(d)] == chosen[d][0] for d in chosen):
            key = (index[positions[0]], index[positions[1]])
            kept_histories[key] = name
            kept_modes.add(modes[index])
    mode = "raw" if "raw" in kept_modes else ("averaged" if kept_modes else None)
    # the dimensionless axes are the dimensions of a dimensionless file and auxiliary
    # coordinates of a physical one: the figures need both
    for name in ("amplitude", "frequency"):
        if name not in sliced:
            raise PlotInputError(f"{path}: has no dimensionless {name!r} coordinate over its "
                                 f"axes {' '.join(dims)}; not a vibrosweep result file")
    return ResultData(path, attrs, sliced, kept_histories, mode,
                      {name: cut_all(group) for name, group in models.items()},
                      selection=chosen, notes=notes, axes=dims)


def _selection_error(path, key, grid, amp, freq, others) -> str:
    if key in (amp, freq):
        why = f"{key} is an axis of every figure, not one to fix"
    else:
        close = ([name for name in others if grid.quantity[name] == key]  # v0 -> v0_um_per_s
                 or difflib.get_close_matches(key, others, n=1))
        why = "not an axis of the file" + (f" (did you mean {close[0]}?)" if close else "")
    allowed = ("the axes to choose from: " + ", ".join(others) if others else
               f"the file has no axis besides {amp} and {freq}: drop --select")
    return f"{path}: --select {key}: {why}; {allowed}"


def _points_result(path, attrs, grid, variables, models, select) -> ResultData:
    if select:
        key = next(iter(select))
        raise SelectionError(f"{path}: --select {key}: the file is a list of points "
                             "(grid_kind = points), with no axes to fix: drop --select")
    result = ResultData(path, attrs, variables, {}, None, models, axes=grid.keys,
                        grid_kind="points")
    try:
        result.amplitude, result.frequency  # noqa: B018  (both must be there)
    except KeyError as exc:
        raise PlotInputError(f"{path}: a list of points without the coordinate {exc} over "
                             "'point'; not a vibrosweep result file") from None
    return result


# ============================================================================ measured data
@dataclass(frozen=True)
class Measured:
    """Measured pull-off points, in the units of the result file's axes."""

    amplitude: np.ndarray
    frequency: np.ndarray
    pull_off: np.ndarray
    error: np.ndarray | None
    source: Path


#: Accepted CSV headers: physical, dimensionless (the optional error column may be absent).
MEASURED_COLUMNS = {
    "physical": ("amplitude_um", "frequency_Hz", "pull_off_N", "pull_off_err_N"),
    "dimensionless": ("amplitude", "frequency", "pull_off", "pull_off_err"),
}


def read_measured(path, result: ResultData) -> Measured:
    """Read measured pull-offs from a CSV file and express them in the result's units.

    Header ``amplitude_um,frequency_Hz,pull_off_N[,pull_off_err_N]`` (µm, Hz, N) or
    ``amplitude,frequency,pull_off[,pull_off_err]`` (dimensionless: X_b/δ_r, 2π f/ω_n,
    F/(π R Δγ0)). Lines starting with ``#`` and blank lines are skipped; other columns are
    ignored. Physical data on a dimensionless result file is refused (the file has no scales
    to convert with); dimensionless data on a physical file is converted with the scales.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as exc:
        raise PlotInputError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    lines = [(n, line) for n, line in enumerate(text.splitlines(), 1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        raise PlotInputError(f"{path}: no header and no data")
    header = [h.strip() for h in next(csv.reader([lines[0][1]]))]
    kind = next((k for k, cols in MEASURED_COLUMNS.items() if set(cols[:3]) <= set(header)),
                None)
    if kind is None:
        raise PlotInputError(
            f"{path}: header {','.join(header)!r} needs the columns "
            f"{','.join(MEASURED_COLUMNS['physical'][:3])} (µm, Hz, N) or "
            f"{','.join(MEASURED_COLUMNS['dimensionless'][:3])} (dimensionless)")
    cols = MEASURED_COLUMNS[kind]
    index = {c: header.index(c) for c in cols if c in header}
    rows = []
    for n, line in lines[1:]:
        cells = next(csv.reader([line]))
        row = []
        for c in cols:
            if c not in index:
                continue
            k = index[c]
            cell = cells[k].strip() if k < len(cells) else ""
            try:
                value = float(cell)
            except ValueError:
                raise PlotInputError(f"{path}:{n}: {c} = {cell!r}: must be a number") from None
            if not math.isfinite(value):
                raise PlotInputError(f"{path}:{n}: {c} = {cell!r}: must be a finite number")
            row.append(value)
        rows.append(row)
    if not rows:
        raise PlotInputError(f"{path}: has a header but no data rows")
    data = np.array(rows, dtype=float)
    amplitude, frequency, pull_off = data[:, 0], data[:, 1], data[:, 2]
    error = data[:, 3] if data.shape[1] > 3 else None
    if kind == "physical" and not result.physical:
        raise PlotInputError(
            f"{path}: is in physical units ({','.join(cols[:3])}) but {result.path} is "
            "dimensionless (no scale_* attributes): give amplitude,frequency,pull_off columns")
    if kind == "dimensionless" and result.physical:
        s = result.attrs
        amplitude = amplitude * float(s["scale_indentation_m"]) * 1e6
        frequency = result.frequency_to_axis(frequency)
        pull_off = pull_off * float(s["scale_force_N"])
        error = None if error is None else error * float(s["scale_force_N"])
    return Measured(amplitude, frequency, pull_off, error, path)


# ============================================================================ helpers
def _wrap(label: str, width: int = 48) -> str:
    return "\n".join(textwrap.wrap(label, width)) if len(label) > width else label


def _broken_at_gaps(t, *ys):
    """Insert NaN where the sampling has a gap (> 20 median steps: periods the envelope method
    skipped), so that lines of raw samples do not join across it. (Averaged histories are
    joined: the period average is smooth across the skipped periods, which is why they could
    be skipped.)"""
    t = np.asarray(t, dtype=float)
    if t.size < 3:
        return (t, *[np.asarray(y, dtype=float) for y in ys])
    dt = np.diff(t)
    gaps = np.flatnonzero(dt > 20 * np.median(dt)) + 1
    return (np.insert(t, gaps, np.nan), *[np.insert(np.asarray(y, dtype=float), gaps, np.nan)
                                         for y in ys])


def _kind_of_history(columns: dict) -> str:
    return "raw" if "radius" in columns else "averaged"


def _jkr_hertz(ax, force_min: float, result: ResultData) -> float:
    """Draw the quasi-static JKR (G = 1) and Hertz curves from ã = 0 down to the force
    ``force_min`` [-] (the most compressive force of the drawn histories, the preload; the
    curves fall monotonically there), so that they end inside the axes instead of being cut
    by them; returns the largest radius drawn [-]."""
    fs, _ = result.force_scale
    rs, _ = result.radius_scale
    f_end = min(float(force_min), 0.0)
    a = np.linspace(0.0, abs(f_end) ** (1 / 3) + 2.0, 4001)[1:]
    largest = 0.0
    for curve, style in ((companion.jkr_curve, dict(color="0.25", lw=1.2, ls="--",
                                                    label="JKR, quasi-static (G = 1)")),
                         (companion.hertz_curve, dict(color="0.55", lw=1.0, ls=":",
                                                      label="Hertz (no adhesion)"))):
        _, force = curve(a)
        below = np.flatnonzero(force < f_end)
        n = int(below[0]) if below.size else a.size
        # end exactly at f_end: interpolate the radius between the last sample above it and
        # the first below
        radius, force = a[:n], force[:n]
        if below.size and n > 0:
            f0, f1 = force[-1], curve(a[n:n + 1])[1][0]
            radius = np.append(radius, a[n - 1] + (a[n] - a[n - 1]) * (f0 - f_end) / (f0 - f1))
            force = np.append(force, f_end)
        ax.plot(force * fs, radius * rs, **style)
        largest = max(largest, float(radius[-1]) if radius.size else 0.0)
    return largest


# ============================================================================ 1. the map
#: Variables the map can draw (``plot --map-variable``) and their titles.
MAP_VARIABLES = {"enhancement": "pull-off enhancement",
                 "vibration_gain": "vibration gain: pull-off / pull-off without vibration"}


def _preload_resonance_line(ax, result: ResultData, k: float, y, unit: str, handles) -> str:
    """The contact resonance at the preload's JKR radius, f_nc(ã0) (companion model), as a
    dashed line across a map whose frequency axis spans it (a legend handle is appended);
    else the note saying where it lies (returned; "" when drawn or undefined: no finite
    spring or preload, or a preload beyond the JKR pull-off)."""
    from matplotlib.lines import Line2D

    preload = result.attr("dimensionless_preload")
    if not (math.isfinite(k) and math.isfinite(preload) and preload < JKR_PULL_OFF):
        return ""
    f0 = float(result.frequency_to_axis(companion.resonance_frequency(
        companion.preload_radius(preload), k)))
    if y.min() <= f0 <= y.max():
        ax.axhline(f0, color="red", ls="--", lw=1.0)
        handles.append(Line2D([], [], color="red", ls="--", lw=1.0,
                              label=f"f_nc at the preload radius = {f0:.4g}{unit}"))
        return ""
    return (f"f_nc at the preload radius = {f0:.4g}{unit} "
            f"({'below' if f0 < y.min() else 'above'} the map)")


def enhancement_map(result: ResultData, variable: str = "enhancement"):
    """Enhancement F̄_po/(3/2) over amplitude × frequency: one cell per grid point, coloured on
    a log scale (and its value written in it on grids up to ANNOTATE_CELLS cells a side), with
    the linear contact resonance drawn over it.

    Each point is the centre of its cell, which spans halfway to the neighbouring points; the
    axes end where the outer cells do (ticks only over the points' range, at the points on
    small grids). The cells are the only representation of the values (no interpolated contours,
    which on a coarse grid disagree with the cells).

    The resonance is the locus f = f_nc(ā) with f_nc = sqrt(k_c(ā)/k) (docs/model.md §4.2) and ā the
    point's ``abar_before_unload`` (the contact stiffened by the vibration): along each
    amplitude, the frequency where f − f_nc(ā) changes sign (linear interpolation between the
    grid points), marked and joined across amplitudes; plus the resonance at the preload
    radius as a dashed line (both only where inside the map, else the title says where).
    Points without a pull-off (detached at onset, time limit, failures, pending) are blank
    and marked.

    A ``points`` file (an adaptive map's, or any list of points) is drawn from its
    triangulation instead (:func:`triangulated_map`).
    """
    if result.grid_kind == "points":
        return triangulated_map(result, variable)
    result.require_product("map")
    a_ax, f_ax = result.amplitude, result.frequency
    if a_ax.values.size < 2 or f_ax.values.size < 2:
        raise MissingData(f"the map needs at least 2 amplitudes and 2 frequencies, the file has "
                          f"{a_ax.values.size} x {f_ax.values.size}")
    enh = result.variables.get(variable)
    if enh is None:
        raise MissingData(f"no {variable!r} variable")
    values = np.asarray(enh.values, dtype=float)
    good = np.isfinite(values) & (values > 0)
    if not good.any():
        raise MissingData("no point of the map has a pull-off yet (status: "
                          + ", ".join(sorted({Status(int(s)).label for s in
                                              result.status().ravel()})) + ")")
    from matplotlib.colors import LogNorm
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter
    fig = _new_figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    x, y = np.asarray(a_ax.values, float), np.asarray(f_ax.values, float)
    z = np.ma.masked_invalid(np.where(good, values, np.nan)).T  # rows: frequency
    lo, hi = float(values[good].min()), float(values[good].max())
    if hi <= lo * 1.0001:
        lo, hi = lo / 1.5, hi * 1.5
    norm = LogNorm(vmin=lo, vmax=hi)
    x_edges, y_edges = cell_edges(x), cell_edges(y)
    mesh = ax.pcolormesh(x_edges, y_edges, z, norm=norm, shading="flat", cmap="viridis")
    cbar = fig.colorbar(mesh, ax=ax)
    cbar.set_label(_wrap(enh.label, 40))
    plain = FuncFormatter(lambda v, _: f"{v:.3g}")
    cbar.formatter = plain
    cbar.minorformatter = plain
    cbar.update_ticks()
    if max(x.size, y.size) <= ANNOTATE_CELLS:
        cmap = mesh.get_cmap()
        for i, j in zip(*np.nonzero(good)):
            r, g, b, _ = cmap(norm(values[i, j]))
            ax.annotate(f"{values[i, j]:.3g}", (x[i], y[j]), xytext=(0, 6),
                        textcoords="offset points", ha="center", va="bottom", fontsize=7,
                        color="black" if 0.299 * r + 0.587 * g + 0.114 * b > 0.5 else "white")
    handles = []
    # the contact resonance, f_nc = sqrt(k_c(ā)/k) at each point's ā before unloading
    notes = []
    unit = f_ax.unit_suffix
    k = result.attr("dimensionless_k")
    abar = result.variables.get("abar_before_unload")
    if abar is not None and math.isfinite(k):
        fnc = result.frequency_to_axis(companion.resonance_frequency(
            np.asarray(abar.values, float), k))
        crossings = resonance_crossings(x, y, fnc)
        if crossings:
            ax.plot(*zip(*crossings), color="red", lw=1.0, marker="D", ms=6, mec="white",
                    mew=0.8, zorder=4, label="f = f_nc(ā before unloading), linear resonance "
                                             "(between grid points)")
            handles.append(ax.lines[-1])
            below = good & (y[None, :] < fnc)
            small = max(x.size, y.size) <= ANNOTATE_CELLS
            if small and below.any():  # which side each point is on: those below, ringed
                ii, jj = np.nonzero(below)
                ring, = ax.plot(x[ii], y[jj], ls="", marker="o", ms=7, mfc="none",
                                mec="red", mew=1.0, zorder=4,
                                label="driven below its resonance, f < f_nc(ā)")
                handles.append(ring)
        elif np.isfinite(fnc).any():
            lo_f, hi_f = float(np.nanmin(fnc)), float(np.nanmax(fnc))
            side = ("below the map" if hi_f < y.min() else "above the map" if lo_f > y.max()
                    else "not crossed along any amplitude")
            span = f"{lo_f:.4g}" if hi_f - lo_f < 1e-3 * hi_f else f"{lo_f:.4g}–{hi_f:.4g}"
            notes.append(f"f_nc(ā before unloading) = {span}{unit} ({side})")
    note = _preload_resonance_line(ax, result, k, y, unit, handles)
    if note:
        notes.insert(0, note)
    note = "; ".join(notes)
    ax.scatter(np.repeat(x, y.size)[good.ravel()], np.tile(y, x.size)[good.ravel()], s=6,
               color="white", edgecolors="none", zorder=3)
    bad = ~good
    if bad.any():
        ii, jj = np.nonzero(bad)
        ax.scatter(x[ii], y[jj], marker="x", color="0.3", s=30, zorder=3)
        handles.append(Line2D([], [], marker="x", color="0.3", ls="",
                              label="no pull-off (" + ", ".join(sorted(
                                  {Status(int(s)).label.replace("_", " ")
                                   for s in result.status()[bad]})) + ")"))
    ax.set_xlim(x_edges[0], x_edges[-1])
    ax.set_ylim(y_edges[0], y_edges[-1])
    _grid_ticks(ax.xaxis, x, (x_edges[0], x_edges[-1]))
    _grid_ticks(ax.yaxis, y, (y_edges[0], y_edges[-1]))
    ax.set_xlabel(_wrap(a_ax.label))
    ax.set_ylabel(_wrap(f_ax.label))
    ax.set_title(result.title(MAP_VARIABLES.get(variable, variable)
                              + (f"\n{_wrap(note, 80)}" if note else "")),
                 fontsize=10)
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.8)
    return fig


#: Cells get their value written in them when the map has at most this many a side.
ANNOTATE_CELLS = 12


def map_triangulation(x, y):
    """The Delaunay triangles of the points (x, y), computed in the unit square of their
    ranges (as the adaptive learner triangulates them: amplitude in µm and frequency in Hz
    are not comparable lengths): an (n_triangles, 3) array of point indices."""
    from scipy.spatial import Delaunay
    x, y = np.asarray(x, float), np.asarray(y, float)
    scaled = np.column_stack([(x - x.min()) / np.ptp(x), (y - y.min()) / np.ptp(y)])
    return Delaunay(scaled).simplices


def triangulated_map(result: ResultData, variable: str = "enhancement"):
    """The map of a ``points`` file: ``variable`` over amplitude × frequency, linear on each
    triangle of the Delaunay triangulation of the stored points (:func:`map_triangulation`;
    the same piecewise-linear interpolant the adaptive learner refines), log colour scale,
    with the triangles' edges and the points drawn over it.

    A triangle with a vertex without a value (no pull-off: detached at onset, time limit,
    failures) is left blank and the vertex marked; pending points (an adaptive map's
    unchosen ones, NaN coordinates) are left out. The linear contact resonance
    f = f_nc(ā before unloading) is the zero contour of f − f_nc(ā) on the same triangles,
    and f_nc at the preload radius a dashed line, where inside the map. Other keys that vary
    between the points (a plain points grid) are named in the title: the map then mixes
    scenes.
    """
    a_ax, f_ax = result.amplitude, result.frequency
    enh = result.variables.get(variable)
    if enh is None:
        raise MissingData(f"no {variable!r} variable")
    x, y = np.asarray(a_ax.values, float), np.asarray(f_ax.values, float)
    status = result.status().ravel()
    placed = np.isfinite(x) & np.isfinite(y) & (status != Status.PENDING)
    x, y, status = x[placed], y[placed], status[placed]
    values = np.asarray(enh.values, dtype=float).ravel()[placed]
    good = np.isfinite(values) & (values > 0)
    if not good.any():
        raise MissingData("no point of the map has a pull-off yet")
    if np.unique(x).size < 2 or np.unique(y).size < 2:
        raise MissingData(f"the map needs points at 2 amplitudes and 2 frequencies at least; "
                          f"the file has {np.unique(x).size} x {np.unique(y).size}")
    from matplotlib.colors import LogNorm
    from matplotlib.lines import Line2D
    from matplotlib.ticker import FuncFormatter
    from matplotlib.tri import Triangulation
    from scipy.spatial import QhullError
    try:
        tri = Triangulation(x, y, map_triangulation(x, y))
    except (QhullError, ValueError):
        raise MissingData("the points lie on one line: no triangulation") from None
    tri.set_mask(~good[tri.triangles].all(axis=1))
    fig = _new_figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    lo, hi = float(values[good].min()), float(values[good].max())
    if hi <= lo * 1.0001:
        lo, hi = lo / 1.5, hi * 1.5
    norm = LogNorm(vmin=lo, vmax=hi)
    mesh = ax.tripcolor(tri, np.where(good, values, lo), norm=norm, shading="gouraud",
                        cmap="viridis")
    cbar = fig.colorbar(mesh, ax=ax)
    cbar.set_label(_wrap(enh.label, 40))
    plain = FuncFormatter(lambda v, _: f"{v:.3g}")
    cbar.formatter = plain
    cbar.minorformatter = plain
    cbar.update_ticks()
    ax.triplot(tri, color="white", lw=0.3, alpha=0.5)
    ax.scatter(x[good], y[good], s=4, color="white", edgecolors="none", zorder=3)
    handles, notes = [], []
    unit = f_ax.unit_suffix
    k = result.attr("dimensionless_k")
    abar = result.variables.get("abar_before_unload")
    if abar is not None and math.isfinite(k):
        fnc = result.frequency_to_axis(companion.resonance_frequency(
            np.asarray(abar.values, float).ravel()[placed], k))
        side = y - fnc
        if np.isfinite(side[good]).all() and side[good].min() < 0 < side[good].max():
            ax.tricontour(tri, np.where(good, side, 0.0), levels=[0.0], colors="red",
                          linewidths=1.0, zorder=4)
            handles.append(Line2D([], [], color="red", lw=1.0,
                                  label="f = f_nc(ā before unloading), linear resonance"))
    note = _preload_resonance_line(ax, result, k, y, unit, handles)
    if note:
        notes.append(note)
    if (~good).any():
        ax.scatter(x[~good], y[~good], marker="x", color="0.3", s=30, zorder=3)
        handles.append(Line2D([], [], marker="x", color="0.3", ls="",
                              label="no pull-off (" + ", ".join(sorted(
                                  {Status(int(s)).label.replace("_", " ")
                                   for s in status[~good]})) + ")"))
    varying = [name for name in result.axes if name in result.variables
               and name not in (result.amplitude_name, result.frequency_name)
               and np.unique(np.asarray(result.variables[name].values)[placed]).size > 1]
    if varying:
        notes.append(f"also varying between points: {', '.join(varying)}")
    form = "adaptive" if result.attrs.get("grid_form") == "adaptive" else "listed"
    pending = int(placed.size - placed.sum())
    count = f"{int(placed.sum())} {form} points" + (f", {pending} pending" if pending else "")
    ax.set_xlim(x.min(), x.max())
    ax.set_ylim(y.min(), y.max())
    ax.set_xlabel(_wrap(a_ax.label))
    ax.set_ylabel(_wrap(f_ax.label))
    ax.set_title(MAP_VARIABLES.get(variable, variable) + f" ({count}, linear on triangles)"
                 + (f"\n{_wrap('; '.join(notes), 80)}" if notes else ""), fontsize=10)
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.8)
    return fig


def cell_edges(points) -> np.ndarray:
    """Edges of the cells around sorted grid points (at least 2): halfway between
    neighbours, and as far beyond the outermost points as the neighbouring half-gap, so that
    every point is the centre of its cell."""
    v = np.asarray(points, dtype=float)
    mid = (v[1:] + v[:-1]) / 2
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def _grid_ticks(axis, points, limits):
    """Ticks at the grid points on a small grid, else the automatic ones; never outside the
    points' range (the outer half-cells hold no value: no tick at a negative amplitude)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter
    v = np.asarray(points, dtype=float)
    if v.size <= ANNOTATE_CELLS:
        ticks = v
    else:
        ticks = [t for t in axis.get_major_locator().tick_values(*limits)
                 if v.min() - 1e-9 * abs(v.min()) <= t <= v.max() + 1e-9 * abs(v.max())]
    axis.set_major_locator(FixedLocator(ticks))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.4g}"))


def resonance_crossings(amplitudes, frequencies, fnc) -> list[tuple[float, float]]:
    """Points (X, f) of the locus f = f_nc(ā): where f − f_nc changes sign between two
    neighbouring grid points, along a frequency column or along an amplitude row (linear
    interpolation; a grid point exactly on it counts once), sorted by amplitude, then f.

    amplitudes, frequencies : the grid's axes; fnc : f_nc(ā) at every point, same units as f.
    """
    x = np.asarray(amplitudes, dtype=float)
    f = np.asarray(frequencies, dtype=float)
    gap = f[None, :] - np.asarray(fnc, dtype=float)  # > 0 above the resonance
    found = {(float(x[i]), float(f[j])) for i, j in zip(*np.nonzero(gap == 0.0))}
    for axis in (0, 1):
        g0 = gap[:-1, :] if axis == 0 else gap[:, :-1]
        g1 = gap[1:, :] if axis == 0 else gap[:, 1:]
        for i, j in zip(*np.nonzero(np.isfinite(g0) & np.isfinite(g1) & (g0 * g1 < 0))):
            t = g0[i, j] / (g0[i, j] - g1[i, j])
            if axis == 0:  # along amplitude, at frequency j
                found.add((float(x[i] + t * (x[i + 1] - x[i])), float(f[j])))
            else:  # along frequency, at amplitude i
                found.add((float(x[i]), float(f[j] + t * (f[j + 1] - f[j]))))
    return sorted(found)


# ============================================================================ 2. pull-off curves
def pull_off_curves(result: ResultData, measured: Measured | None = None):
    """Pull-off vs amplitude, one curve per frequency (error bars: ``pull_off_error``;
    open markers: ill-conditioned points), the quasi-static JKR value 3/2 for reference and
    the measured points when given. A ``points`` file: one marker per point, in the colour of
    its frequency."""
    po = result.pull_off
    values = np.asarray(po.values, dtype=float)
    if not np.isfinite(values).any():
        raise MissingData("no point has a pull-off yet (status: " + ", ".join(sorted(
            {Status(int(s)).label for s in result.status().ravel()})) + ")")
    if result.grid_kind == "points":
        return _points_pull_off(result, measured)
    fig = _new_figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    x = np.asarray(result.amplitude.values, float)
    freqs = np.asarray(result.frequency.values, float)
    fs, _ = result.force_scale
    err = result.variables.get("pull_off_error")
    err = None if err is None else np.asarray(err.values, float) * fs
    ill = result.variables.get("ill_conditioned")
    ill = None if ill is None else np.asarray(ill.values, int).astype(bool)
    uf = result.frequency.unit_suffix
    colors = {}
    drawn = [j for j in range(freqs.size) if np.isfinite(values[:, j]).any()]
    if len(drawn) > MAX_CURVES:
        drawn = [drawn[k] for k in np.unique(np.round(np.linspace(0, len(drawn) - 1,
                                                                  MAX_CURVES)).astype(int))]
    for j in drawn:
        f = freqs[j]
        col = values[:, j]
        if not np.isfinite(col).any():
            continue
        line = ax.errorbar(x, col, yerr=None if err is None else np.where(
            np.isfinite(err[:, j]), err[:, j], 0.0), marker="o", ms=5, capsize=2,
            label=f"f = {f:.4g}{uf}")
        color = line[0].get_color()
        colors[j] = color
        if ill is not None and ill[:, j].any():
            ax.plot(x[ill[:, j]], col[ill[:, j]], "o", ms=9, mfc="none", mec=color)
    if ill is not None and ill.any():
        ax.plot([], [], "o", ms=9, mfc="none", mec="0.3", label="ill-conditioned")
    _companion_lines(ax, result, x, drawn, colors, values)
    ax.axhline(JKR_PULL_OFF * fs, color="0.4", ls="--", lw=1.0,
               label="quasi-static JKR pull-off (3/2)")
    if measured is not None:
        _overlay_measured(ax, measured, freqs, colors, uf)
    ax.set_xlabel(_wrap(result.amplitude.label))
    ax.set_ylabel(_wrap(po.label))
    n_with = sum(np.isfinite(values[:, j]).any() for j in range(freqs.size))
    ax.set_title(result.title("pull-off force vs vibration amplitude" + (
        f" ({len(drawn)} of {n_with} frequencies)" if len(drawn) < n_with else "")),
        fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _points_pull_off(result: ResultData, measured: Measured | None):
    """Pull-off vs amplitude of a list of points: markers (the points need not lie on
    lines), one colour per frequency (the MAX_CURVES most populated ones; the others grey)."""
    values = np.asarray(result.pull_off.values, dtype=float)
    x = np.asarray(result.amplitude.values, float)
    freqs = np.asarray(result.frequency.values, float)
    fs, _ = result.force_scale
    uf = result.frequency.unit_suffix
    fig = _new_figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    unique, counts = np.unique(freqs, return_counts=True)
    coloured = set(unique[np.argsort(-counts, kind="stable")[:MAX_CURVES]])
    colors = {}
    for k, f in enumerate(unique):
        sel = (freqs == f) & np.isfinite(values)
        if not sel.any():
            continue
        order = np.argsort(x[sel])
        color = f"C{len(colors) % 10}" if f in coloured else "0.6"
        ax.plot(x[sel][order], values[sel][order], "o", ms=6, color=color,
                label=f"f = {f:.4g}{uf}" if f in coloured else None)
        colors[int(np.flatnonzero(freqs == f)[0])] = color
    if len(unique) > len(coloured):
        ax.plot([], [], "o", color="0.6", label=f"{len(unique) - len(coloured)} other "
                                                "frequencies")
    ax.axhline(JKR_PULL_OFF * fs, color="0.4", ls="--", lw=1.0,
               label="quasi-static JKR pull-off (3/2)")
    if measured is not None:
        _overlay_measured(ax, measured, freqs, colors, uf)
    ax.set_xlabel(_wrap(result.amplitude.label))
    ax.set_ylabel(_wrap(result.pull_off.label))
    varying = [name for name in result.axes if name in result.variables
               and name not in (result.amplitude_name, result.frequency_name)
               and np.unique(result.variables[name].values).size > 1]
    ax.set_title(f"pull-off force vs vibration amplitude ({values.size} points)"
                 + (f"\nalso varying between points: {', '.join(varying)}" if varying else ""),
                 fontsize=10)
    ax.legend(fontsize=8)
    return fig


def _companion_lines(ax, result: ResultData, x, columns, colors, values):
    """The pull-offs of the companion models in the file's groups at the frequencies
    ``columns``: the frequency's colour, the model's line style (and Shui et al.'s
    large-amplitude estimate as written, dash-dotted); a log axis when they reach far above
    the root model's."""
    drawn = []
    fs, _ = result.force_scale
    for name, variables in result.models.items():
        if "pull_off" not in variables:
            continue
        curves = [(MODEL_STYLES.get(name, "--"), f"model {name}",
                   np.asarray(result.model_pull_off(variables).values, dtype=float))]
        if "large_amplitude_estimate" in variables:
            estimate = np.asarray(variables["large_amplitude_estimate"].values, float) * fs
            # it is 0 without vibration (it neglects the JKR terms): nothing to draw there
            curves.append((ESTIMATE_STYLE, f"{name}: large-amplitude estimate",
                           np.where(estimate > 0, estimate, np.nan)))
        for style, label, other in curves:
            for j in columns:
                col = other[:, j]
                if np.isfinite(col).any():
                    ax.plot(x, col, ls=style, marker="." if style != ESTIMATE_STYLE else "",
                            ms=4, lw=1.2 if style != ESTIMATE_STYLE else 0.8,
                            color=colors.get(j, f"C{j % 10}"))
            ax.plot([], [], ls=style, color="0.3", label=label)
            drawn.append(other)
    if drawn:
        ax.plot([], [], ls=MODEL_STYLES.get(result.model, "-"), marker="o", color="0.3",
                label=f"model {result.model}")
        everything = np.concatenate([values.ravel()] + [d.ravel() for d in drawn])
        positive = everything[np.isfinite(everything) & (everything > 0)]
        if positive.size and positive.max() > 30 * np.nanmax(values):
            ax.set_yscale("log")


def _overlay_measured(ax, measured: Measured, freqs, colors, uf):
    for f in np.unique(measured.frequency):
        sel = measured.frequency == f
        near = np.flatnonzero(np.isclose(freqs, f, rtol=5e-3))
        color = colors.get(int(near[0])) if near.size else None
        ax.errorbar(measured.amplitude[sel], measured.pull_off[sel],
                    yerr=None if measured.error is None else measured.error[sel],
                    marker="s", ms=6, ls="none", mfc="none", color=color,
                    capsize=2, label=f"measured, f = {f:.4g}{uf}")


# ============================================================================ 3. radius vs force
def radius_force_figure(result: ResultData, limit: int = MAX_HISTORIES):
    """Mean contact radius vs mean spring force through the test, one curve per point with a
    history; raw histories add the oscillating trace (thin) and its one-period average; the
    quasi-static JKR and Hertz curves for reference."""
    points = _history_selection(result, limit, "radius_force")
    fig = _new_figure(figsize=(7.0, 5.0), layout="constrained")
    ax = fig.add_subplot()
    fs, fu = result.force_scale
    rs, ru = result.radius_scale
    a_max = 0.0
    labels = None
    averaged = 0
    for i, j in points:
        cols = result.history(i, j)
        mean = _mean_series(result, i, j, cols)
        color = None
        if _kind_of_history(cols) == "raw":
            _, f_raw, a_raw = _broken_at_gaps(cols["time"].values, cols["spring_force"].values,
                                              cols["radius"].values)
            line, = ax.plot(f_raw * fs, a_raw * rs, lw=0.4, alpha=0.35)
            color = line.get_color()
            a_max = max(a_max, float(np.nanmax(cols["radius"].values)))
        if mean is not None:
            t, abar, fbar, labels = mean
            ax.plot(fbar * fs, abar * rs, lw=1.6, color=color, label=result.point_label(i, j))
            a_max = max(a_max, float(np.nanmax(abar)))
            averaged += 1
        elif color is not None:
            ax.plot([], [], color=color, label=result.point_label(i, j) + " (raw)")
    f_lo, f_hi = _force_range(result, points)
    a_max = max(a_max, _jkr_hertz(ax, f_lo, result))
    if labels is None:  # raw only, too sparse to average
        labels = ("spring reaction F_k", "contact radius a")
    ax.set_xlabel(_wrap(f"{labels[0]} [{fu}]"))
    ax.set_ylabel(_wrap(f"{labels[1]} [{ru}]"))
    # the histories, the JKR pull-off (3/2) and the reference curves' ends, with a margin
    lo, hi = min(f_lo, 0.0), max(f_hi, JKR_PULL_OFF)
    pad = 0.05 * (hi - lo)
    ax.set_xlim((lo - pad) * fs, (hi + pad) * fs)
    ax.set_ylim(0.0, a_max * 1.05 * rs)
    title = "contact radius vs spring force through the test"
    if result.history_mode == "raw":
        title += ("\n(thin: raw samples; thick: one-period average)" if averaged else
                  "\n(raw samples; too sparse for period averages: lower output.raw_stride)")
    ax.set_title(result.title(title), fontsize=10)
    ax.legend(fontsize=7, loc="best")
    return fig


def _force_range(result, points) -> tuple[float, float]:
    """The smallest and largest spring force of the drawn histories [-]."""
    lo, hi = math.inf, -math.inf
    for i, j in points:
        cols = result.history(i, j)
        f = cols.get("mean_spring_force", cols.get("spring_force")).values
        lo, hi = min(lo, float(np.nanmin(f))), max(hi, float(np.nanmax(f)))
    return lo, hi


def _history_selection(result: ResultData, limit: int, kind: str) -> list[tuple[int, int]]:
    result.require_product(kind)
    if not result.histories:
        raise MissingData("no histories in the file (run with --set output.histories=averaged "
                          "or raw)")
    return result.history_points(limit)


def _mean_series(result: ResultData, i: int, j: int, cols: dict):
    """(t, ā, F̄_k, (force long_name, radius long_name)) of a point, dimensionless: the averaged
    history, or the one-period average of a raw history dense enough to average (≥ 8 samples
    per period), else None."""
    if "mean_radius" in cols:
        return (cols["time"].values, cols["mean_radius"].values,
                cols["mean_spring_force"].values,
                (cols["mean_spring_force"].long_name, cols["mean_radius"].long_name))
    t = np.asarray(cols["time"].values, float)
    amplitude = float(result.variables["amplitude"].values[i])
    if amplitude == 0:
        return (t, cols["radius"].values, cols["spring_force"].values,
                (cols["spring_force"].long_name, cols["radius"].long_name))
    period = 2 * math.pi / float(result.variables["frequency"].values[j])
    t_on = result.attr("dimensionless_vibration_on", 0.0)
    if t.size < 3 or np.median(np.diff(t)) > period / 8:
        return None
    ends = np.arange(max(t_on, t[0]) + period, t[-1], period / 4)
    if ends.size < 2:
        return None
    abar = companion.period_moving_average(t, cols["radius"].values, period, ends)
    fbar = companion.period_moving_average(t, cols["spring_force"].values, period, ends)
    # windows that span a gap of the raw samples (periods skipped by the envelope method) are
    # not averages of the motion: leave them out
    gap = np.flatnonzero(np.diff(t) > period / 2)
    if gap.size:
        lo, hi = t[gap], t[gap + 1]
        spans = np.array([np.any((lo < e) & (hi > e - period)) for e in ends])
        abar, fbar = np.where(spans, np.nan, abar), np.where(spans, np.nan, fbar)
    return (ends - period / 2, abar, fbar,
            ("period-averaged spring reaction", "period-averaged contact radius"))


# ============================================================================ 4. time histories
def time_history_figure(result: ResultData, limit: int = MAX_HISTORIES):
    """ā(t) (top) and F̄_k(t) (bottom) of the points with histories, with the protocol's
    events: vibration on, unloading start (attributes) and each point's pull-off
    (``t_pull_off``). Raw histories add the oscillating trace (thin)."""
    points = _history_selection(result, limit, "history")
    fig = _new_figure(figsize=(7.5, 6.5), layout="constrained")
    ax_a, ax_f = fig.subplots(2, 1, sharex=True)
    ts, tu_ = result.time_scale
    fs, fu = result.force_scale
    rs, ru = result.radius_scale
    labels = None
    time_label = None
    t_pull = result.variables.get("t_pull_off")
    for i, j in points:
        cols = result.history(i, j)
        time_label = time_label or cols["time"].long_name
        color = None
        if _kind_of_history(cols) == "raw":
            t, a_raw, f_raw = _broken_at_gaps(cols["time"].values, cols["radius"].values,
                                              cols["spring_force"].values)
            line, = ax_a.plot(t * ts, a_raw * rs, lw=0.4, alpha=0.35)
            color = line.get_color()
            ax_f.plot(t * ts, f_raw * fs, lw=0.4, alpha=0.35, color=color)
        mean = _mean_series(result, i, j, cols)
        if mean is not None:
            t, abar, fbar, labels = mean
            t = np.asarray(t, dtype=float)
            line, = ax_a.plot(t * ts, abar * rs, lw=1.5, color=color,
                              label=result.point_label(i, j))
            color = line.get_color()
            ax_f.plot(np.asarray(t) * ts, fbar * fs, lw=1.5, color=color)
        elif color is not None:
            ax_a.plot([], [], color=color, label=result.point_label(i, j) + " (raw)")
        if t_pull is not None and math.isfinite(float(t_pull.values[i, j])):
            tp = float(t_pull.values[i, j]) * ts
            for ax in (ax_a, ax_f):
                ax.axvline(tp, color=color, ls=":", lw=1.0)
    unit = "" if tu_ == "1" else f" {tu_}"
    events = [("vibration on", result.attr("dimensionless_vibration_on"), "-."),
              ("unloading starts", result.attr("dimensionless_unloading_start"), "--")]
    for name, t, style in events:
        if math.isfinite(t):
            for ax in (ax_a, ax_f):
                ax.axvline(t * ts, color="0.3", ls=style, lw=0.9)
            ax_f.plot([], [], color="0.3", ls=style, lw=0.9,
                      label=f"{name} (t = {t * ts:.4g}{unit})")
    ax_f.plot([], [], color="0.3", ls=":", lw=1.0, label="pull-off (t_pull_off, per point)")
    if labels is None:
        labels = ("spring reaction F_k", "contact radius a")
    ax_a.set_ylabel(_wrap(f"{labels[1]} [{ru}]", 36))
    ax_f.set_ylabel(_wrap(f"{labels[0]} [{fu}]", 36))
    if result.physical:
        ax_f.set_xlabel("time [s]")
    else:
        name = (time_label or "dimensionless time").replace(" (period centre)", "")
        ax_f.set_xlabel(_wrap(f"{name} [1]"))
    ax_a.set_title(result.title("mean contact radius and spring reaction through the test"),
                   fontsize=10)
    ax_a.legend(fontsize=7, loc="best")
    ax_f.legend(fontsize=7, loc="upper left")
    return fig


# ============================================================================ 5. preload study
def preload_resonance_figure(result: ResultData):
    """Resonance curves of a preload study: the steady indentation amplitude δ̃_A/X̃_b (top)
    and contact-radius amplitude ã_A/ā (bottom, log) vs frequency, one curve per amplitude,
    with the small-amplitude limit (the full model linearised with its spring kept, at the
    rest radius, solid black; at each point's mean radius, thin dashes), docs/model.md §4.2's
    linear estimate (dotted) and the linear contact resonance at the preload radius. Points that did not
    settle onto a periodic state (status time_limit: e.g. a slowly modulated oscillation
    near the resonance) or detached are left out and counted in the title."""
    if result.attrs.get("study_kind") != "preload":
        raise MissingData("resonance curves need a preload-study file ([study] kind = "
                          "\"preload\")")
    result.require_product("resonance")
    v = result.variables
    ratio = np.asarray(v["indentation_amplitude_ratio"].values, float)
    status = result.status()
    steady = status == Status.STEADY
    if not steady.any():
        raise MissingData("no point of the preload study reached a periodic state yet")
    fig = _new_figure(figsize=(7.0, 7.0), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    freq = np.asarray(result.frequency.values, float)
    amp = result.amplitude
    ua = amp.unit_suffix
    radius_ratio = np.asarray(v["radius_amplitude_ratio"].values, float)
    lin_spring = np.asarray(v["linear_indentation_amplitude_ratio_with_spring"].values, float)
    for i, a in enumerate(amp.values):
        ok = steady[i]
        if not ok.any():
            continue
        color = f"C{i % 10}"
        top.plot(freq[ok], ratio[i, ok], "o-", ms=3, color=color, label=f"X = {a:.4g}{ua}")
        top.plot(freq[ok], lin_spring[i, ok], "--", lw=0.8, color=color)
        bottom.semilogy(freq[ok], radius_ratio[i, ok], "o-", ms=3, color=color)
    k = result.attr("dimensionless_k")
    zeta = result.attr("dimensionless_zeta")
    a0 = companion.preload_radius(result.attr("dimensionless_preload"))
    f_nc = float(companion.resonance_frequency(a0, k))
    # the small-amplitude limit as a curve: both linear estimates at the rest radius on a
    # fine grid (the points' own, at their mean radius, are the thin coloured dashes)
    dense = np.linspace(float(np.min(v["frequency"].values)), float(np.max(v["frequency"].values)),
                        2000)
    top.plot(result.frequency_to_axis(dense),
             companion.indentation_amplitude_ratio_with_spring(dense, a0, k, zeta), "-",
             color="0.15", lw=1.0, label="linear, spring kept, at the rest radius (X → 0)")
    top.plot(result.frequency_to_axis(dense),
             companion.indentation_amplitude_ratio(dense, a0, k, zeta), ":", color="0.15",
             lw=1.0, label="linear estimate of docs/model.md 4.2, at the rest radius")
    top.plot([], [], "--", lw=0.8, color="0.3", label="linear, spring kept, at each point's ā")
    if math.isfinite(f_nc):
        for ax in (top, bottom):
            ax.axvline(float(result.frequency_to_axis(f_nc)), color="0.5", lw=0.8, ls="-.")
        top.plot([], [], "-.", color="0.5", label="contact resonance at the preload radius")
    top.set_yscale("log")
    top.set_ylabel(_wrap(v["indentation_amplitude_ratio"].label))
    bottom.set_ylabel(_wrap(v["radius_amplitude_ratio"].label))
    bottom.set_xlabel(_wrap(result.frequency.label))
    left_out = int((~steady).sum())
    top.set_title(result.title("preload study: steady oscillation amplitudes"
                               + (f"\n({left_out} of {steady.size} points not periodic or "
                                  "detached: left out)" if left_out else "")), fontsize=10)
    top.legend(fontsize=7)
    return fig


#: kind -> figure function (the ``pull_off`` one also takes the measured points).
FIGURES = {
    "map": enhancement_map,
    "pull_off": pull_off_curves,
    "radius_force": radius_force_figure,
    "history": time_history_figure,
    "resonance": preload_resonance_figure,
}


def default_kinds(result: ResultData) -> tuple[str, ...]:
    """The kinds drawn when none is asked for: those of the file's study."""
    if result.attrs.get("study_kind") == "preload":
        return ("resonance",)
    ensemble = "pull_off_p50" in result.variables
    return tuple(k for k in KINDS if k != "resonance"
                 and (ensemble or k not in ENSEMBLE_KINDS))


def make_figure(kind: str, result: ResultData, measured: Measured | None = None,
                map_variable: str = "enhancement"):
    """The figure of one kind (MissingData if the file cannot give it); ``map_variable``:
    what the map draws (:data:`MAP_VARIABLES`)."""
    if kind == "pull_off":
        return pull_off_curves(result, measured)
    if kind == "map":
        return enhancement_map(result, map_variable)
    if kind in ENSEMBLE_KINDS:
        from .ensemble_plots import FIGURES as ENSEMBLE_FIGURES
        return ENSEMBLE_FIGURES[kind](result)
    return FIGURES[kind](result)


__all__ = ["KINDS", "FIGURES", "MAX_HISTORIES", "MissingData", "PlotInputError",
           "MatplotlibMissing", "Quantity", "ResultData", "Measured", "MEASURED_COLUMNS",
           "require_matplotlib", "default_kinds", "load_result", "read_measured", "enhancement_map",
           "pull_off_curves", "radius_force_figure", "time_history_figure",
           "preload_resonance_figure", "make_figure", "SelectionError", "FORMAT_VERSIONS",
           "unit_text", "cell_edges", "resonance_crossings", "triangulated_map",
           "map_triangulation"]
