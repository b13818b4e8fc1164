"""The output lock (vibrosweep.locking) with real processes: one holder at a time, a refusal
that names the holder, no sidecar left behind, and no crash where flock is missing."""
from __future__ import annotations

import errno
import subprocess
import sys
import textwrap

import pytest

from vibrosweep import locking
from vibrosweep.locking import OutputBusy, lock_output, lock_path

HOLD = textwrap.dedent("""
    import sys, time
    from vibrosweep.locking import lock_output
    lock = lock_output(sys.argv[1])
    print("locked", flush=True)
    sys.stdin.readline()
    lock.release()
""")

#: Lock and release the same output in a loop; while holding, own an O_EXCL marker file:
#: two holders at once would find the marker there and fail.
HAMMER = textwrap.dedent("""
    import os, sys
    from vibrosweep.locking import OutputBusy, lock_output
    out, marker, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3])
    got = 0
    while got < rounds:
        try:
            lock = lock_output(out)
        except OutputBusy:
            continue
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)  # FileExistsError: 2 holders
        os.close(fd)
        os.unlink(marker)
        lock.release()
        got += 1
""")


def test_a_second_holder_is_refused_with_the_holders_pid_in_one_line(tmp_path):
    output = tmp_path / "out.h5"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(output)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "locked\n"
        with pytest.raises(OutputBusy) as refused:
            lock_output(output)
        message = str(refused.value)
        assert message == (f"{output}: is open in another process (another vibrosweep run, pid "
                           f"{holder.pid}, is writing this file); wait for it to finish or "
                           "choose another output with -o")
        assert refused.value.errno == errno.EBUSY
    finally:
        holder.stdin.write("\n")
        holder.stdin.close()
        assert holder.wait(timeout=30) == 0
        holder.stdout.close()
    assert not lock_path(output).exists()  # released: the sidecar is deleted
    lock = lock_output(output)  # and the lock is free again
    lock.release()


def test_a_holder_killed_leaves_an_inert_sidecar_that_the_next_run_takes_over(tmp_path):
    output = tmp_path / "out.h5"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(output)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    assert holder.stdout.readline() == "locked\n"
    holder.kill()
    holder.wait()
    holder.stdin.close()
    holder.stdout.close()
    assert lock_path(output).exists()
    lock = lock_output(output)
    assert lock.held
    lock.release()
    assert not lock_path(output).exists()


def test_the_sidecar_deleted_by_its_holder_is_never_locked_by_two(tmp_path):
    """Three processes lock, hold and release (deleting the sidecar) one output 300 times
    each. A process that opened the sidecar just before its holder deleted it locks a file
    that is gone; without the inode check it would hold the lock beside the next one."""
    output, marker = tmp_path / "out.h5", tmp_path / "held"
    procs = [subprocess.Popen([sys.executable, "-c", HAMMER, str(output), str(marker), "300"],
                              stderr=subprocess.PIPE, text=True) for _ in range(3)]
    errors = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    for proc in procs:
        proc.stderr.close()
    assert all(code == 0 for code, _ in errors), errors
    assert not lock_path(output).exists()


def test_a_file_system_without_flock_runs_unlocked_and_leaves_nothing(tmp_path, monkeypatch):
    """Some NFS setups answer flock with ENOLCK: best effort, the run goes on unlocked."""
    def no_flock(fd, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(locking.fcntl, "flock", no_flock)
    lock = lock_output(tmp_path / "out.h5")
    assert not lock.held
    assert list(tmp_path.iterdir()) == []
    lock.release()
