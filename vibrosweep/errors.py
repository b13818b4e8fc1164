"""The errors the library raises, one type per thing a caller can act on.

=====================  ==================================================  ===============
error                  what it means                                       CLI exit code
=====================  ==================================================  ===============
``ConfigError``        the config (file, dict, override) is invalid        2
``OutputError``        the output file cannot be created, resumed or       2
                       read (another config's, damaged, locked, a folder
                       that does not exist)
``BackendError``       the execution backend cannot be used                2
``RunFailed``          the run stopped part-way (a full disk, a dead       1
                       worker, a backend that gave up); every finished
                       point is kept
``RunInterrupted``     Ctrl-C or SIGTERM; every finished point is kept     130
=====================  ==================================================  ===============

Every message is one line that names the file, the key or the cause and what to do.
``RunInterrupted`` is a ``KeyboardInterrupt``, so that a notebook's interrupt stays one.
"""
from __future__ import annotations


class VibrosweepError(Exception):
    """Base class of the library's errors (all but :class:`RunInterrupted`)."""


class OutputError(VibrosweepError):
    """The result file cannot be created, resumed or read."""


class BackendError(VibrosweepError, RuntimeError):
    """The execution backend cannot be used (not installed, scheduler unreachable)."""


class RunFailed(VibrosweepError):
    """A run stopped before its end; ``stored`` of ``total`` points are in the file.

    ``damaged``: HDF5 itself failed half-way through a write (see
    :attr:`vibrosweep.store.ResultStore.damaged`); the process should end without freeing
    h5py's objects (the CLI calls ``os._exit``).
    """

    def __init__(self, message: str, stored=None, total=None, damaged: bool = False):
        super().__init__(message)
        self.stored, self.total, self.damaged = stored, total, damaged


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C (or SIGTERM) during a run; ``stored`` of ``total`` points are in the file."""

    def __init__(self, message: str, stored=None, total=None):
        super().__init__(message)
        self.stored, self.total = stored, total

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "interrupted"
