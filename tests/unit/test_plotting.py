"""Reading result files for figures (:mod:`vibrosweep.plotting`) on synthetic files written
by hand with h5py: format version 1 (no ``format_version``; axes ``amplitude``, ``frequency``)
and version 2 (``format_version`` = 2, ``axes``, ``grid_kind``, one dimension per axis named
after its config key, ``quantity`` on every dimension coordinate, histories
``histories/p{i0}_{i1}_…`` with ``{dim}_index`` and ``{dim}`` attributes).
"""
from __future__ import annotations

import h5py
import numpy as np
import pytest

pytest.importorskip("matplotlib")

from vibrosweep import plotting  # noqa: E402

STATUS_MEANINGS = ("pending detached detached_at_onset time_limit wall_time_limit "
                   "solver_failure step_limit evaluated no_solution steady")
DIMENSIONLESS = {"dimensionless_k": 0.0774, "dimensionless_zeta": 0.0317,
                 "dimensionless_v0": 9.168e-4, "dimensionless_alpha": 0.531,
                 "dimensionless_preload": -6.547, "dimensionless_rate": -1.0,
                 "dimensionless_vibration_on": 5.0, "dimensionless_unloading_start": 20.0}


def write_file(path, axes, variables, attrs, histories=(), aux=()):
    """A result file: ``axes`` [(name, values, units, long_name, quantity)] as dimension
    scales in that order; ``variables`` {name: (array over every axis, units, long_name)};
    ``aux`` [(name, dims, values, units, long_name)] auxiliary coordinates; ``histories``
    [(group name, index tuple, {column: array})] with ``{dim}_index`` and ``{dim}``
    attributes."""
    with h5py.File(path, "w") as f:
        f.attrs["fingerprint"] = "synthetic"
        for key, value in attrs.items():
            f.attrs[key] = value
        scales = {}
        for name, values, units, long_name, quantity in axes:
            d = f.create_dataset(name, data=np.asarray(values, float))
            d.make_scale(name)
            d.attrs.update(units=units, long_name=long_name)
            if quantity is not None:
                d.attrs["quantity"] = quantity
            scales[name] = d
        names = [a[0] for a in axes]

        def attach(dset, dims):
            for k, dim in enumerate(dims):
                dset.dims[k].attach_scale(scales[dim])

        for name, dims, values, units, long_name in aux:
            d = f.create_dataset(name, data=np.asarray(values, float))
            d.attrs.update(units=units, long_name=long_name)
            attach(d, dims)
        for name, (values, units, long_name) in variables.items():
            d = f.create_dataset(name, data=values)
            d.attrs.update(units=units, long_name=long_name)
            if name == "status":
                d.attrs["flag_values"] = np.arange(10, dtype=np.int8)
                d.attrs["flag_meanings"] = STATUS_MEANINGS
            attach(d, names)
        group = f.create_group("histories")
        for gname, index, columns in histories:
            g = group.create_group(gname)
            for dim, i in zip(names, index):
                g.attrs[f"{dim}_index"] = np.int64(i)
                g.attrs[dim] = np.float64(f[dim][i])
            for column, values in columns.items():
                d = g.create_dataset(column, data=np.asarray(values, float))
                d.attrs.update(units="1", long_name=column.replace("_", " "))
    return path


def averaged_history(t_end=30.0, n=50):
    t = np.linspace(0.0, t_end, n)
    return {"time": t, "mean_radius": 2.5 - 0.05 * t, "mean_spring_force": -6.5 + 0.5 * t}


def v1_file(path, n_amplitude=3, n_frequency=2, histories=()):
    amplitude = np.linspace(0.0, 8.0, n_amplitude)
    frequency = np.linspace(10.0, 25.0, n_frequency)
    shape = (n_amplitude, n_frequency)
    pull = 9.0 + amplitude[:, None] + 0.1 * frequency[None, :]
    return write_file(
        path,
        [("amplitude", amplitude, "1", "vibration amplitude X_b / delta_r", None),
         ("frequency", frequency, "1", "vibration angular frequency 2 pi f / omega_n", None)],
        {"pull_off": (pull, "1", "pull-off force"),
         "enhancement": (pull / 1.5, "1", "pull-off enhancement over the JKR value 3/2"),
         "t_pull_off": (np.full(shape, 25.0), "1", "time of the pull-off"),
         "status": (np.ones(shape, np.int8), "1", "outcome")},
        {"units_of_config": "dimensionless", **DIMENSIONLESS}, histories)


# ------------------------------------------------------------------------------ histories
def test_histories_are_placed_by_their_index_attributes_past_999(tmp_path):
    """The store names groups a{i:03d}_f{j:03d}: index 1000 is 'a1000_f001', which fixed
    slices of the name skipped (and 'a1000_f1000' would have read as another point)."""
    path = v1_file(tmp_path / "wide.h5", n_amplitude=1001, n_frequency=2, histories=[
        ("a000_f000", (0, 0), averaged_history()),
        ("a1000_f001", (1000, 1), averaged_history(40.0))])
    data = plotting.load_result(path)
    assert sorted(data.histories) == [(0, 0), (1000, 1)]
    assert data.histories[(1000, 1)] == "a1000_f001"
    np.testing.assert_allclose(data.history(1000, 1)["time"].values[-1], 40.0)


def test_a_history_group_without_index_attributes_is_not_guessed_from_its_name(tmp_path):
    path = v1_file(tmp_path / "h.h5", histories=[("a001_f001", (1, 1), averaged_history())])
    with h5py.File(path, "a") as f:
        del f["histories/a001_f001"].attrs["amplitude_index"]
    assert plotting.load_result(path).histories == {}
