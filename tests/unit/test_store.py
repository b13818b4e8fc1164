"""Tests of vibrosweep.store: layout as xarray sees it, resume, errors, and a real SIGKILL."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import warnings

import h5py
import numpy as np
import pytest

from vibrosweep.status import Status, flag_attributes
from vibrosweep.store import Axis, ResultStore, StoreCorrupt, StoreMismatch, Variable

AMPLITUDES = np.array([0.0, 2.0, 4.0])
FREQUENCIES = np.array([16.6, 25.0, 40.0, 60.0])


def make_spec():
    """Axes, variables and extra coordinates of a small 3 x 4 sweep (also used by the child)."""
    axes = [Axis("amplitude", AMPLITUDES, "1", "dimensionless vibration amplitude"),
            Axis("frequency", FREQUENCIES, "1", "dimensionless vibration frequency")]
    variables = [Variable("pull_off", "f8", "1", "pull-off force"),
                 Variable("n_steps", "i8", "1", "number of solver steps"),
                 Variable("status", "i1", "1", "outcome of the run", flag_attributes())]
    extra = [("amplitude_um", "amplitude", AMPLITUDES * 0.5, "um", "vibration amplitude")]
    return axes, variables, extra


def open_store(path, fingerprint="fp-1", **kwargs):
    axes, variables, extra = make_spec()
    attrs = {"config": {"grid": {"n": 3}}, "version": "0.1.0", "seed": 7, "rtol": 1e-8,
             "weights": [1, 2, 3]}
    return ResultStore.open(path, axes=axes, variables=variables, fingerprint=fingerprint,
                            attrs=attrs, extra_coords=extra, **kwargs)


def point_values(i, j):
    """Values of point (i, j), different for every point so mix-ups show."""
    return {"pull_off": 1.5 + i + 0.1 * j, "n_steps": 100 * i + j, "status": Status.DETACHED}


def open_xarray(path, **kwargs):
    """xarray.open_dataset with every warning an error (imported here: the child skips it)."""
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = xr.open_dataset(path, engine="h5netcdf", **kwargs)
        ds.load()
    ds.close()
    return ds


def test_resume_keeps_earlier_points(tmp_path):
    path = tmp_path / "out.h5"
    first = [(0, 0), (1, 2), (2, 3)]
    with open_store(path) as store:
        assert not store.done().any()
        for i, j in first:
            store.write_point((i, j), point_values(i, j))
    with open_store(path) as store:
        expected = np.zeros((3, 4), bool)
        for i, j in first:
            expected[i, j] = True
        np.testing.assert_array_equal(store.done(), expected)
        data = store.read()
        for i, j in first:
            assert data["pull_off"][i, j] == point_values(i, j)["pull_off"]
            assert data["n_steps"][i, j] == point_values(i, j)["n_steps"]
        for i, j in zip(*np.nonzero(~store.done())):
            store.write_point((i, j), point_values(i, j))
        assert store.done().all()
    with open_store(path) as store:
        data = store.read()
        assert store.attrs["fingerprint"] == "fp-1"
    for i in range(3):
        for j in range(4):
            assert data["pull_off"][i, j] == point_values(i, j)["pull_off"]


def test_xarray_opens_root_without_warnings(tmp_path):
    path = tmp_path / "out.h5"
    with open_store(path) as store:
        store.write_point((1, 2), point_values(1, 2))
        store.write_point((0, 3), {"status": Status.SOLVER_FAILURE, "n_steps": 5})
    ds = open_xarray(path)
    assert ds["pull_off"].dims == ("amplitude", "frequency")
    assert set(ds.sizes) == {"amplitude", "frequency"}
    assert dict(ds.sizes) == {"amplitude": 3, "frequency": 4}
    np.testing.assert_array_equal(ds["amplitude"].values, AMPLITUDES)
    np.testing.assert_array_equal(ds["frequency"].values, FREQUENCIES)
    np.testing.assert_array_equal(ds["amplitude_um"].values, AMPLITUDES * 0.5)
    assert ds["amplitude_um"].dims == ("amplitude",)
    assert ds["amplitude_um"].attrs["units"] == "um"
    for name in list(ds.data_vars) + list(ds.coords):
        assert isinstance(ds[name].attrs["units"], str), name
        assert isinstance(ds[name].attrs["long_name"], str), name
    assert set(ds.data_vars) == {"pull_off", "n_steps", "status"}
    assert ds["status"].dtype == np.int8
    assert ds["n_steps"].dtype == np.int64
    assert ds["status"].attrs["flag_meanings"].split()[0] == "pending"
    np.testing.assert_array_equal(ds["status"].attrs["flag_values"], [int(s) for s in Status])
    assert ds["pull_off"].values[1, 2] == 2.7
    assert ds["n_steps"].values[1, 2] == 102
    assert ds["status"].values[1, 2] == Status.DETACHED
    assert ds["status"].values[0, 3] == Status.SOLVER_FAILURE
    assert np.isnan(ds["pull_off"].values[0, 3])  # not given -> fill
    written = np.zeros((3, 4), bool)
    written[1, 2] = True
    assert np.isnan(ds["pull_off"].values[~written]).all()
    written[0, 3] = True
    assert (ds["status"].values[~written] == Status.PENDING).all()
    assert (ds["n_steps"].values[~written] == 0).all()
    assert json.loads(ds.attrs["config"]) == {"grid": {"n": 3}}
    assert ds.attrs["version"] == "0.1.0"
    assert ds.attrs["fingerprint"] == "fp-1"
    np.testing.assert_array_equal(ds.attrs["weights"], [1, 2, 3])


def test_history_group_opens_with_xarray(tmp_path):
    path = tmp_path / "out.h5"
    t = np.linspace(0.0, 10.0, 11)
    with open_store(path) as store:
        store.write_point((0, 1), point_values(0, 1), history={"time": t, "force": np.sin(t)},
                          history_attrs={"time": {"units": "1", "long_name": "time"},
                                         "force": {"units": "1", "long_name": "contact force"}})
        # rewriting replaces the group, also with another length
        store.write_point((0, 2), point_values(0, 2), history={"time": t, "force": t})
        store.write_point((0, 2), point_values(0, 2), history={"time": t[:4], "force": -t[:4]},
                          history_attrs={"force": {"units": "1", "long_name": "contact force"}})
        assert set(store.read_history((0, 1))) == {"time", "force"}
        with pytest.raises(KeyError):
            store.read_history((2, 2))
        store.write_point((1, 1), point_values(1, 1), history={"time": t})
        store.write_point((1, 1), {"status": Status.TIME_LIMIT})  # rewrite: stale parts go
        with pytest.raises(KeyError):
            store.read_history((1, 1))
        assert np.isnan(store.read()["pull_off"][1, 1])
        with pytest.raises(ValueError, match="one length"):
            store.write_point((2, 2), point_values(2, 2), history={"time": t, "force": t[:3]})
        with pytest.raises(ValueError, match="numeric"):
            store.write_point((2, 2), point_values(2, 2), history={"label": ["a", "b"]})
        assert not store.done()[2, 2]
    hist = open_xarray(path, group="histories/p0_1")
    assert hist["force"].dims == ("sample",)
    np.testing.assert_allclose(hist["force"].values, np.sin(t))
    np.testing.assert_allclose(hist["time"].values, t)
    assert hist["force"].attrs["units"] == "1"
    assert hist["time"].attrs["long_name"] == "time"
    assert hist.attrs["frequency"] == 25.0
    hist2 = open_xarray(path, group="histories/p0_2")
    np.testing.assert_allclose(hist2["force"].values, -t[:4])
    assert hist2.sizes["sample"] == 4
    root = open_xarray(path)  # the histories group does not disturb the root
    assert set(root.data_vars) == {"pull_off", "n_steps", "status"}


def test_other_fingerprint_is_mismatch_and_overwrite_recreates(tmp_path):
    path = tmp_path / "out.h5"
    with open_store(path) as store:
        store.write_point((0, 0), point_values(0, 0))
    with pytest.raises(StoreMismatch, match="different config"):
        open_store(path, fingerprint="fp-2")
    with open_store(path, fingerprint="fp-2", overwrite=True) as store:
        assert not store.done().any()
        assert store.attrs["fingerprint"] == "fp-2"
    with open_store(path, fingerprint="fp-2") as store:
        assert not store.done().any()


def test_shape_mismatch_on_resume(tmp_path):
    path = tmp_path / "out.h5"
    open_store(path).close()
    axes, variables, _ = make_spec()
    axes[1] = Axis("frequency", FREQUENCIES[:2], "1", "dimensionless vibration frequency")
    with pytest.raises(StoreMismatch, match="shape"):
        ResultStore.open(path, axes=axes, variables=variables, fingerprint="fp-1", attrs={})
    axes, variables, _ = make_spec()
    variables[1] = Variable("n_steps", "i4", "1", "number of solver steps")
    with pytest.raises(StoreMismatch, match="dtype"):
        ResultStore.open(path, axes=axes, variables=variables, fingerprint="fp-1", attrs={})


def test_garbage_file_is_corrupt(tmp_path):
    path = tmp_path / "out.h5"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(StoreCorrupt, match="not an HDF5 file") as info:
        open_store(path)
    assert str(path) in str(info.value)


def test_truncated_hdf5_is_corrupt(tmp_path):
    path = tmp_path / "out.h5"
    open_store(path).close()
    path.write_bytes(path.read_bytes()[:1000])
    with pytest.raises(StoreCorrupt, match=str(path)):
        open_store(path)


def test_hdf5_without_layout_is_corrupt(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(StoreCorrupt, match="not a vibrosweep result file") as info:
        open_store(path)
    assert str(path) in str(info.value)
    with open_store(path, overwrite=True) as store:  # overwrite replaces anything
        assert store.done().shape == (3, 4)


def test_missing_folder_is_oserror(tmp_path):
    path = tmp_path / "no" / "such" / "out.h5"
    with pytest.raises(OSError, match="does not exist"):
        open_store(path)
    assert not path.parent.exists()


def test_no_temporary_file_left(tmp_path):
    open_store(tmp_path / "out.h5").close()
    assert [p.name for p in tmp_path.iterdir()] == ["out.h5"]


def test_write_point_checks_its_input(tmp_path):
    with open_store(tmp_path / "out.h5") as store:
        with pytest.raises(KeyError, match="unknown"):
            store.write_point((0, 0), {"status": 1, "pulloff": 1.0})
        with pytest.raises(ValueError, match="status"):
            store.write_point((0, 0), {"pull_off": 1.0})
        with pytest.raises(ValueError, match="integer"):
            store.write_point((0, 0), {"status": 1, "n_steps": 1.5})
        with pytest.raises(ValueError, match="range"):
            store.write_point((0, 0), {"status": 300})
        with pytest.raises(IndexError):
            store.write_point((3, 0), {"status": 1})
        assert not store.done().any()


def test_close_twice_and_use_after_close(tmp_path):
    store = open_store(tmp_path / "out.h5")
    store.close()
    store.close()
    with pytest.raises(ValueError, match="closed"):
        store.done()


CHILD = """
import sys, time
sys.path.insert(0, {tests!r})
from test_store import open_store, point_values
path, k = sys.argv[1], int(sys.argv[2])
store = open_store(path)
points = [(i, j) for i in range(3) for j in range(4)]
for n, (i, j) in enumerate(points):
    if n == k and k >= 0:
        print("ready", flush=True)
        time.sleep(60)
    store.write_point((i, j), point_values(i, j), history={{"x": [float(n)] * 50}})
    print(n, flush=True)
    if k < 0 and n == len(points) - 1:
        time.sleep(60)
"""


def run_child(path, k):
    script = CHILD.format(tests=os.path.dirname(os.path.abspath(__file__)))
    return subprocess.Popen([sys.executable, "-c", script, str(path), str(k)],
                            stdout=subprocess.PIPE, text=True)


def check_consistent(path):
    """Every point marked done holds exactly its values."""
    with open_store(path) as store:
        done, data = store.done(), store.read()
        for i, j in zip(*np.nonzero(done)):
            assert data["pull_off"][i, j] == point_values(i, j)["pull_off"]
            assert data["n_steps"][i, j] == point_values(i, j)["n_steps"]
            assert len(store.read_history((i, j))["x"]) == 50
        return done


@pytest.mark.parametrize("k", [0, 5])
def test_sigkill_after_k_points_keeps_them(tmp_path, k):
    path = tmp_path / "out.h5"
    child = run_child(path, k)
    try:
        for line in child.stdout:
            if line.strip() == "ready":
                break
        else:
            pytest.fail(f"child exited early with code {child.wait()}")
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
        child.stdout.close()
    assert child.returncode == -signal.SIGKILL
    done = check_consistent(path)
    assert done.sum() == k
    assert done.ravel()[:k].all()


def test_sigkill_while_writing_leaves_a_consistent_file(tmp_path):
    """Kill at an arbitrary moment during writing: the file opens, done points are complete."""
    path = tmp_path / "out.h5"
    child = run_child(path, -1)
    try:
        reported = -1
        for line in child.stdout:
            reported = int(line)
            if reported >= 3:
                break
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait()
        child.stdout.close()
    done = check_consistent(path)
    assert done.sum() >= reported + 1


def test_file_open_in_another_process_is_oserror_not_corrupt(tmp_path):
    path = tmp_path / "out.h5"
    child = run_child(path, 0)  # opens the store, then waits
    try:
        assert child.stdout.readline().strip() == "ready"
        with pytest.raises(OSError, match="open in another process"):
            open_store(path)
    finally:
        child.kill()
        child.wait()
        child.stdout.close()


# ------------------------------------------------------------------------- one writer, publish
def test_a_store_holds_the_output_lock_until_closed(tmp_path):
    from vibrosweep.locking import OutputBusy, lock_path

    path = tmp_path / "r.h5"
    store = open_store(path)
    assert lock_path(path).exists()
    with pytest.raises(OutputBusy, match="another vibrosweep run"):
        open_store(path)  # resuming it
    with pytest.raises(OutputBusy):
        open_store(path, overwrite=True)  # or replacing it
    store.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.h5"]  # no sidecar, no .tmp
    open_store(path).close()


@pytest.mark.parametrize("hard_links", [True, False], ids=["link", "no hard links"])
def test_a_new_file_never_replaces_one_that_appeared_meanwhile(tmp_path, monkeypatch,
                                                               hard_links):
    from vibrosweep import store as store_module
    from vibrosweep.locking import OutputBusy

    if not hard_links:
        def no_link(src, dst):
            raise OSError(1, "Operation not permitted")  # EPERM, as on vfat
        monkeypatch.setattr(store_module.os, "link", no_link)
    path, tmp = tmp_path / "r.h5", tmp_path / ".r.h5.tmp1"
    path.write_bytes(b"the other's")
    tmp.write_bytes(b"ours")
    with pytest.raises(OutputBusy, match="was created by another process"):
        store_module._publish(tmp, path, overwrite=False)
    assert path.read_bytes() == b"the other's"
    store_module._publish(tmp, path, overwrite=True)  # --overwrite replaces it
    assert path.read_bytes() == b"ours" and not tmp.exists()
    tmp.write_bytes(b"new")
    (tmp_path / "s.h5").unlink(missing_ok=True)
    store_module._publish(tmp, tmp_path / "s.h5", overwrite=False)
    assert (tmp_path / "s.h5").read_bytes() == b"new" and not tmp.exists()


def test_a_ctrl_c_during_a_point_write_waits_for_the_write(tmp_path):
    """A SIGINT that arrives while a point is written is acted on after it: the point is
    complete (values and status), then KeyboardInterrupt is raised."""
    import os
    import signal

    import vibrosweep.store as store_module

    with open_store(tmp_path / "out.h5") as store:
        original = store._write_slab

        def interrupted_write(*args, **kwargs):
            os.kill(os.getpid(), signal.SIGINT)  # delivered now, mid-write
            original(*args, **kwargs)

        store._write_slab = interrupted_write
        with pytest.raises(KeyboardInterrupt):
            store.write_point((1, 2), point_values(1, 2))
        data = store.read()
        assert data["status"][1, 2] == point_values(1, 2)["status"]
        assert data["pull_off"][1, 2] == point_values(1, 2)["pull_off"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert store_module._DEFERRED_SIGNALS


def test_a_batch_of_points_is_stored_as_its_points_one_by_one(tmp_path):
    """write_points across two rows (a slab of 2 x 4 with four points in it) gives the same
    file as write_point on each; the points outside the batch stay pending and NaN; a batch
    that rewrites a done point replaces it."""
    batch = [(0, 2), (0, 3), (1, 0), (1, 1)]
    with open_store(tmp_path / "batch.h5") as store:
        store.write_points([((i, j), point_values(i, j), None, None) for i, j in batch])
        together = store.read()
    with open_store(tmp_path / "single.h5") as store:
        for i, j in batch:
            store.write_point((i, j), point_values(i, j))
        single = store.read()
    for name in ("pull_off", "n_steps", "status"):
        np.testing.assert_array_equal(together[name], single[name])
    assert np.isnan(together["pull_off"][0, 0]) and together["status"][1, 2] == 0
    assert (together["status"] != 0).sum() == 4
    with open_store(tmp_path / "batch.h5") as store:
        again = {**point_values(0, 3), "pull_off": -1.0}
        store.write_points([((0, 3), again, None, None), ((2, 3), point_values(2, 3), None, None)])
        data = store.read()
    assert data["pull_off"][0, 3] == -1.0 and data["pull_off"][2, 3] == point_values(2, 3)["pull_off"]
    assert data["pull_off"][0, 2] == point_values(0, 2)["pull_off"]
    with pytest.raises(ValueError, match="twice"):
        with open_store(tmp_path / "batch.h5") as store:
            store.write_points([((0, 0), point_values(0, 0), None, None)] * 2)
