"""One writer per result file: an exclusive advisory lock held for a whole run.

HDF5's own file lock only exists while the file is open, so it cannot stop two runs that
start together on a file that does not exist yet: both lay out their own temporary file and
publish it, and the first keeps writing into a file nobody will see. :func:`lock_output`
closes that gap with ``flock(LOCK_EX | LOCK_NB)`` on a sidecar ``.<name>.lock`` beside the
output, taken before the result file is created or opened and released when the run ends.

The sidecar is deleted when the lock is released, so a folder holds no lock file while no run
writes there. Deleting it is safe because it is unlinked while the lock is still held, and a
run that locked a file that was unlinked meanwhile notices (the path no longer names the
inode it locked) and tries again on the new one. A run killed with SIGKILL leaves its sidecar
behind; that file is inert (the kernel dropped the lock with the process) and the next run on
the same output reuses and deletes it.

The lock is advisory: it binds vibrosweep runs, not other programs. Where the file system has
no ``flock`` (some NFS setups answer ENOLCK, some FUSE file systems EOPNOTSUPP) the run goes on
without the lock, best effort, as before: the no-clobber publication of a new file
(``store.ResultStore.open``) and HDF5's own lock are then the only defences.
"""
from __future__ import annotations

import errno
import os
from pathlib import Path

try:
    import fcntl
except ImportError:  # not POSIX: no flock, best effort only
    fcntl = None

#: errno values of a file system that does not support flock: run without the lock.
_NO_FLOCK = {errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOTSUP, errno.ENOSYS, errno.EINVAL}


class OutputBusy(OSError):
    """Another run holds the lock of this output file (or created it meanwhile). Its text is
    one line for a person (no ``[Errno N]`` prefix)."""

    def __str__(self) -> str:
        return self.strerror


def lock_path(output: Path) -> Path:
    """The sidecar lock file of ``output``: ``.<name>.lock`` in the same folder."""
    output = Path(output)
    return output.with_name(f".{output.name}.lock")


class OutputLock:
    """The held lock of one output file (see :func:`lock_output`); release it once."""

    def __init__(self, path: Path, fd: int | None):
        self.path = path
        self._fd = fd  # None: the file system has no flock, nothing is held

    @property
    def held(self) -> bool:
        """False where the file system does not support flock (best effort)."""
        return self._fd is not None

    def release(self) -> None:
        """Delete the sidecar and drop the lock; releasing twice is fine.

        The sidecar is unlinked *before* the lock is dropped: a run waiting on this inode
        then finds the path gone or pointing elsewhere and locks afresh.
        """
        if self._fd is None:
            return
        fd, self._fd = self._fd, None
        try:
            if _same_file(fd, self.path):
                self.path.unlink()
        except OSError:
            pass  # a read-only or vanished folder: the lock still goes with the close
        os.close(fd)


def lock_output(output) -> OutputLock:
    """Take the exclusive lock of ``output`` for this process, or raise :class:`OutputBusy`.

    The message of OutputBusy is one line naming the file and the holder's pid (written into
    the sidecar by the holder; "pid unknown" if it could not be read). The folder must
    exist and be writable (the caller checks that first).
    """
    output = Path(output)
    path = lock_path(output)
    if fcntl is None:
        return OutputLock(path, None)
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_pid(fd)
            os.close(fd)
            who = f"pid {holder}" if holder else "pid unknown"
            raise OutputBusy(errno.EBUSY,
                             f"{output}: is open in another process (another vibrosweep run, "
                             f"{who}, is writing this file); wait for it to finish or choose "
                             "another output with -o") from None
        except OSError as exc:
            os.close(fd)
            if exc.errno in _NO_FLOCK:
                path.unlink(missing_ok=True)  # a sidecar that cannot lock is only clutter
                return OutputLock(path, None)
            raise
        if _same_file(fd, path):
            break
        os.close(fd)  # the holder deleted the sidecar while we waited: lock the new one
    try:  # who holds it, for the message of a refused run; not needed for the lock itself
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
    except OSError:
        pass  # e.g. no byte free on the disk: the lock holds all the same
    return OutputLock(path, fd)


def _same_file(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the inode open as ``fd``."""
    try:
        on_disk = os.stat(path)
    except FileNotFoundError:
        return False
    held = os.fstat(fd)
    return (held.st_dev, held.st_ino) == (on_disk.st_dev, on_disk.st_ino)


def _read_pid(fd: int) -> int | None:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        return int(text) if text.isdigit() else None
    except (OSError, ValueError):
        return None
