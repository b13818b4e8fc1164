"""Reading result files as xarray Datasets, for this and the previous format version.

Format 2 (:data:`vibrosweep.store.FORMAT_VERSION`) is netCDF-4 as xarray reads it: one
dimension per grid axis, named after its config key, physical values as the dimension
coordinates of a physical config. Format 1 files (written before ``format_version`` existed)
have dimensions ``amplitude`` and ``frequency`` of dimensionless values; for a physical one
:func:`open_result` makes ``amplitude_um`` and ``frequency_Hz`` the dimension coordinates, so
that files of both versions align on the same physical grid.
"""
from __future__ import annotations

from pathlib import Path

import h5py

from .errors import OutputError
from .store import FORMAT_VERSION

#: The format versions :func:`open_result` reads.
READABLE_VERSIONS = (1, FORMAT_VERSION)


def format_version(path) -> int:
    """The format version of a result file (1 when it has no ``format_version``)."""
    path = Path(path)
    if not path.exists():
        raise OutputError(f"{path}: no such file")
    if not h5py.is_hdf5(path):
        raise OutputError(f"{path}: is not an HDF5 file")
    try:
        with h5py.File(path, "r", locking=False) as file:
            if "fingerprint" not in file.attrs or "status" not in file:
                raise OutputError(f"{path}: is not a vibrosweep result file (no fingerprint "
                                  "or status)")
            version = file.attrs.get("format_version", 1)
    except OSError as exc:
        raise OutputError(f"{path}: cannot be read ({' '.join(str(exc).split())})") from None
    try:
        return int(version)
    except (TypeError, ValueError):
        raise OutputError(f"{path}: format_version = {version!r} is not a version this "
                          "vibrosweep knows") from None


def open_result(path, group: str | None = None, *, load: bool = True):
    """The result file ``path`` as an ``xarray.Dataset`` (needs xarray and h5netcdf).

    group : a companion model's group (e.g. "shui2020"); None: the root model.
    load : read everything into memory and close the file (default); False: a lazy dataset
        that keeps the file open (close it with ``ds.close()``).

    Raises OutputError for a missing, foreign or damaged file, a group it does not have, or
    a format version this release does not read.
    """
    import xarray as xr
    version = format_version(path)
    if version not in READABLE_VERSIONS:
        raise OutputError(f"{path}: is a result file of format version {version}; this "
                          f"vibrosweep reads versions {', '.join(map(str, READABLE_VERSIONS))}: "
                          "upgrade vibrosweep to read it")
    if group is not None:
        with h5py.File(path, "r", locking=False) as file:
            node = file.get(group)
            if not isinstance(node, h5py.Group) or "model_kind" not in node.attrs:
                names = sorted(n for n, g in file.items()
                               if isinstance(g, h5py.Group) and "model_kind" in g.attrs)
                raise OutputError(f"{path}: has no model group {group!r}; its groups: "
                                  f"{', '.join(names) or 'none'}")
    try:
        ds = xr.open_dataset(path, engine="h5netcdf", group=group)
    except (OSError, ValueError) as exc:
        raise OutputError(f"{path}: cannot be opened ({' '.join(str(exc).split())})") from None
    if load:
        ds = ds.load()
        ds.close()
    if version == 1:
        ds = _from_version_1(ds)
    return ds


def _from_version_1(ds):
    """A format-1 dataset indexed by its physical axes where it has them."""
    swaps = {dim: physical for dim, physical in (("amplitude", "amplitude_um"),
                                                 ("frequency", "frequency_Hz"))
             if physical in ds.coords and ds[physical].dims == (dim,)}
    if swaps:
        ds = ds.swap_dims(swaps)
    ds.attrs["format_version_read"] = 1
    return ds


def dataset_from_image(image: bytes):
    """An ``xarray.Dataset`` (in memory) from the bytes of an in-memory result file."""
    import io

    import xarray as xr
    with xr.open_dataset(io.BytesIO(image), engine="h5netcdf") as ds:
        return ds.load()
