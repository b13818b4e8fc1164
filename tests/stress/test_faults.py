"""Crashed and interrupted sweeps (issue #6), with real processes and signals, no mocks.

After each fault the output file must open, hold every point that had finished (every JSON
line printed is a stored point: the CLI stores and flushes a point before printing it), mark
nothing as finished that had not (each point marked done is bit for bit the point of an
uninterrupted run), and the same command run again must complete the rest.

Faults: a worker killed with SIGKILL while ``run -j 2`` works, the parent killed, Ctrl-C
(SIGINT to the whole process group, as a terminal sends it), a full disk (a small tmpfs,
mounted here as root; skipped where mounting is not allowed), a truncated or corrupted output
file on resume, and two runs writing the same output at once. (``tests/integration/test_cli.py``
covers SIGKILL and SIGINT of a ``-j 1`` run.)
"""
from __future__ import annotations

import json
import os
import queue
import select
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from scenes import study_toml

from vibrosweep.cli import main
from vibrosweep.status import Status

VIBROSWEEP = Path(sys.executable).with_name("vibrosweep")
pytestmark = pytest.mark.skipif(not VIBROSWEEP.exists(), reason=f"{VIBROSWEEP} not installed")

AMPLITUDES = [0.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]
FREQUENCIES = [12.0, 20.0]
TOTAL = len(AMPLITUDES) * len(FREQUENCIES)
#: 16 points (15 runs) of 0.02-0.5 s: long enough to be hit mid-sweep, short enough to redo
#: small_run = "workers": workers even where the run would be cheaper in process: they are hit
SWEEP = study_toml({"amplitude": AMPLITUDES, "frequency": FREQUENCIES}, rate=-0.3,
                   solver={"method": "dopri5"}, execution={"small_run": "workers"})
#: Stored variables compared bit for bit with the uninterrupted run.
COMPARED = ("pull_off", "t_detach", "abar_before_unload", "fbar_before_unload", "n_steps",
            "n_rejected", "pull_off_error", "status", "shared")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep run in one go (-j 1, in this process): {variable: array}."""
    folder = tmp_path_factory.mktemp("reference")
    config = folder / "sweep.toml"
    config.write_text(SWEEP)
    result = CliRunner().invoke(main, ["run", str(config), "-o", str(folder / "ref.h5"), "-j",
                                       "1", "-q"], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    return read(folder / "ref.h5")


@pytest.fixture
def config(tmp_path):
    path = tmp_path / "sweep.toml"
    path.write_text(SWEEP)
    return path


def read(path: Path) -> dict:
    """Every dataset of a result file (it must open)."""
    with h5py.File(path, "r") as f:
        return {name: f[name][()] for name in f if isinstance(f[name], h5py.Dataset)}


class Run:
    """``vibrosweep run`` in its own session (so a Ctrl-C can go to its process group), with
    its stdout JSON lines collected by a thread."""

    def __init__(self, config: Path, output: Path, *extra: str, jobs: int = 2):
        self.proc = subprocess.Popen(
            [str(VIBROSWEEP), "run", str(config), "-o", str(output), "-j", str(jobs), "--json",
             *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True)
        self.lines: "queue.Queue[str]" = queue.Queue()
        self.stdout: list[str] = []
        self._errors: list[str] = []
        self._stop = threading.Event()
        # raw, non-blocking reads: a worker or loky's resource tracker that outlives the parent
        # keeps the pipes open, and a blocked read (or close) would hang the test
        self._readers = [threading.Thread(target=self._pump, args=(self.proc.stdout, True),
                                          daemon=True),
                         threading.Thread(target=self._pump, args=(self.proc.stderr, False),
                                          daemon=True)]
        for reader in self._readers:
            reader.start()

    def _pump(self, pipe, is_stdout: bool):
        fd = pipe.fileno()
        pending = b""
        while True:
            ready, _, _ = select.select([fd], [], [], 0.1)
            if not ready:
                if self._stop.is_set():
                    break
                continue
            chunk = os.read(fd, 65536)
            if not chunk:
                break
            pending += chunk
            *complete, pending = pending.split(b"\n")
            for line in complete:
                self._emit(line.decode() + "\n", is_stdout)
        if pending:
            self._emit(pending.decode(errors="replace"), is_stdout)

    def _emit(self, text: str, is_stdout: bool):
        if is_stdout:
            self.lines.put(text)
        else:
            self._errors.append(text)

    @property
    def stderr(self) -> str:
        return "".join(self._errors)

    def wait_lines(self, n: int, timeout: float = 180.0) -> None:
        deadline = time.monotonic() + timeout
        while len(self.stdout) < n:
            try:
                self.stdout.append(self.lines.get(timeout=max(0.01, deadline - time.monotonic())))
            except queue.Empty:
                self.kill()
                pytest.fail(f"only {len(self.stdout)} lines after {timeout} s: {self.stderr}")

    def workers(self) -> set[int]:
        return loky_children(self.proc.pid)

    def finish(self, timeout: float = 180.0) -> int:
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            pytest.fail(f"the run did not end within {timeout} s")
        self._drain()
        return self.proc.returncode

    def watch(self, timeout: float = 180.0, grace: float = 20.0) -> tuple[int, set, set]:
        """Wait for the run to end, noting its loky workers on the way; then give them
        ``grace`` seconds to go. Returns (exit code, workers seen, workers still alive);
        the survivors are killed (by PID) so that they release the pipes."""
        seen: set[int] = set()
        deadline = time.monotonic() + timeout
        while self.proc.poll() is None and time.monotonic() < deadline:
            seen |= self.workers()
            time.sleep(0.05)
        if self.proc.poll() is None:
            self.kill()
            pytest.fail(f"the run did not end within {timeout} s")
        alive = wait_gone(seen, grace)
        for pid in alive:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        wait_gone(alive, 10)
        self._drain()
        return self.proc.returncode, seen, alive

    def kill(self):
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait()
        self._drain()

    def _drain(self):
        """Collect what the readers have after the process ended; a pipe still held open by
        an orphan is abandoned after a short while."""
        deadline = time.monotonic() + 5.0
        for reader in self._readers:
            reader.join(timeout=max(0.0, deadline - time.monotonic()))
        self._stop.set()
        for reader in self._readers:
            reader.join(timeout=5.0)
        while not self.lines.empty():
            self.stdout.append(self.lines.get())
        self.proc.stdout.close()
        self.proc.stderr.close()

    def printed(self) -> set[tuple[int, int]]:
        """Grid points of the complete JSON lines (a line cut by a kill is not counted)."""
        points = set()
        for line in self.stdout:
            if line.endswith("\n"):
                row = json.loads(line)
                points.add((AMPLITUDES.index(row["amplitude"]),
                            FREQUENCIES.index(row["frequency"])))
        return points


def loky_children(pid: int) -> set[int]:
    """PIDs of the loky worker processes among the children of ``pid`` (from /proc)."""
    found = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            children = (task / "children").read_text().split()
        except OSError:
            continue
        for child in map(int, children):
            try:
                if b"LokyProcess" in Path(f"/proc/{child}/cmdline").read_bytes():
                    found.add(child)
            except OSError:
                pass
    return found


def wait_gone(pids, timeout: float = 60.0) -> set[int]:
    deadline = time.monotonic() + timeout
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        alive = {p for p in alive if Path(f"/proc/{p}").exists()
                 and "Z" not in _state(p)}
        time.sleep(0.1)
    return alive


def _state(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return "Z"


def assert_consistent(output: Path, printed: set, reference: dict) -> set:
    """The file opens; every printed point is stored; every stored point is the reference's.
    Returns the stored points."""
    data = read(output)
    done = data["status"] != Status.PENDING
    stored = {tuple(map(int, ij)) for ij in np.argwhere(done)}
    assert printed <= stored, f"printed but not stored: {printed - stored}"
    assert set(np.unique(data["status"])) <= {int(s) for s in Status}
    for name in COMPARED:
        np.testing.assert_array_equal(data[name][done], reference[name][done], err_msg=name)
    return stored


def assert_resumes(config: Path, output: Path, reference: dict, stored: set, *extra: str):
    """The same command completes exactly the missing points, to the reference map."""
    again = subprocess.run([str(VIBROSWEEP), "run", str(config), "-o", str(output), "-j", "1",
                            "--json", *extra], capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    assert "Traceback" not in again.stderr
    assert f"{TOTAL} grid points, {len(stored)} already done" in again.stderr
    rows = [json.loads(line) for line in again.stdout.splitlines()]
    redone = {(AMPLITUDES.index(r["amplitude"]), FREQUENCIES.index(r["frequency"]))
              for r in rows}
    assert redone == {(i, j) for i in range(len(AMPLITUDES))
                      for j in range(len(FREQUENCIES))} - stored
    data = read(output)
    assert (data["status"] != Status.PENDING).all()
    for name in COMPARED:
        np.testing.assert_array_equal(data[name], reference[name], err_msg=name)


# --------------------------------------------------------------------------- a worker killed
@pytest.fixture(scope="module")
def worker_killed(tmp_path_factory):
    """A -j 2 sweep whose first loky worker is SIGKILLed after two points were printed."""
    folder = tmp_path_factory.mktemp("worker_killed")
    config = folder / "sweep.toml"
    config.write_text(SWEEP)
    output = folder / "out.h5"
    run = Run(config, output)
    run.wait_lines(2)
    workers = run.workers()
    assert workers, "no loky worker found among the children of the parent"
    os.kill(min(workers), signal.SIGKILL)
    returncode = run.finish()
    return config, output, run, returncode, workers


def test_a_worker_killed_mid_sweep_loses_no_finished_point_and_resumes(worker_killed,
                                                                         reference):
    config, output, run, returncode, workers = worker_killed
    assert returncode not in (0, -signal.SIGKILL), run.stderr  # the parent saw it and failed
    stored = assert_consistent(output, run.printed(), reference)
    assert len(stored) < TOTAL, "the sweep finished before the kill: make the runs slower"
    assert not wait_gone(workers), "loky workers outlived the failed sweep"
    assert sorted(p.name for p in output.parent.iterdir()) == ["out.h5", "sweep.toml"]
    assert_resumes(config, output, reference, stored)


def test_a_worker_killed_mid_sweep_is_reported_in_one_clear_line(worker_killed):
    _, _, run, returncode, _ = worker_killed
    assert "Traceback" not in run.stderr, run.stderr
    last = run.stderr.strip().splitlines()[-1]
    assert "worker" in last and "run the same command again" in last


# --------------------------------------------------------------------------- the parent killed
@pytest.fixture(scope="module")
def parent_killed(tmp_path_factory):
    """A -j 2 sweep whose parent alone is SIGKILLed after two points were printed: (config,
    output, the Run, its exit code, its workers, those alive 5 s later). The survivors are
    then killed by PID, so that nothing is left behind."""
    folder = tmp_path_factory.mktemp("parent_killed")
    config = folder / "sweep.toml"
    config.write_text(SWEEP)
    output = folder / "out.h5"
    run = Run(config, output)
    run.wait_lines(2)
    workers = run.workers()
    assert workers
    os.kill(run.proc.pid, signal.SIGKILL)  # the parent only: its workers must notice
    returncode = run.finish()
    alive = wait_gone(workers, 5.0)
    for pid in alive:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    wait_gone(alive, 10.0)
    return config, output, run, returncode, workers, alive


def test_the_parent_killed_mid_sweep_loses_nothing_and_resumes(parent_killed, reference):
    config, output, run, returncode, _, _ = parent_killed
    assert returncode == -signal.SIGKILL
    stored = assert_consistent(output, run.printed(), reference)
    assert len(stored) < TOTAL
    leftovers = {p.name for p in output.parent.iterdir()} - {"out.h5", "sweep.toml"}
    # no temporary file; the lock's sidecar stays (inert: the kernel dropped the lock with
    # the process), and the next run takes it over and deletes it
    assert leftovers <= {".out.h5.lock"}, leftovers
    assert_resumes(config, output, reference, stored)
    assert sorted(p.name for p in output.parent.iterdir()) == ["out.h5", "sweep.toml"]


def test_the_parent_killed_leaves_no_worker_behind(parent_killed):
    _, _, _, _, workers, alive = parent_killed
    assert not alive, f"{len(alive)} of {len(workers)} workers alive 5 s after the parent died"


@pytest.mark.slow
def test_ctrl_c_with_workers_stops_cleanly_and_resumes(tmp_path, config, reference):
    """SIGINT to the whole process group, parent and workers, as a terminal's Ctrl-C."""
    output = tmp_path / "out.h5"
    run = Run(config, output)
    run.wait_lines(2)
    workers = run.workers()
    os.killpg(run.proc.pid, signal.SIGINT)
    assert run.finish() == 130, run.stderr
    # a SIGINT that lands in a weakref callback of the parent is printed by Python as
    # "Exception ignored in: ..." with a traceback (seen once in ~10 runs): noise, not a crash
    text = "\n".join(block for block in run.stderr.split("Exception ignored in")[1:])
    assert "Traceback" not in run.stderr.replace(text, ""), run.stderr
    stored = assert_consistent(output, run.printed(), reference)
    assert (f"interrupted: {len(stored)} of {TOTAL} points are stored in {output}; run the "
            "same command again") in run.stderr
    assert not wait_gone(workers)
    assert_resumes(config, output, reference, stored)


# ------------------------------------------------------------------------- two runs at once
def test_a_second_run_on_the_same_output_is_refused_while_the_first_finishes(tmp_path, config,
                                                                             reference):
    output = tmp_path / "out.h5"
    first = Run(config, output, jobs=1)
    first.wait_lines(1)
    # the first run is paused while the others try: it cannot finish (and let them in) during
    # their start-up, which took longer than its whole sweep in 1 of 3 runs; a stopped process
    # keeps its lock
    os.kill(first.proc.pid, signal.SIGSTOP)
    try:
        for extra in ((), ("--overwrite",)):  # neither a resume nor a replacement gets in
            second = subprocess.run([str(VIBROSWEEP), "run", str(config), "-o", str(output),
                                     "-j", "1", *extra], capture_output=True, text=True,
                                    timeout=120)
            assert second.returncode == 2, second.stderr
            [line] = second.stderr.splitlines()
            assert line == (f"Error: {output}: is open in another process (another vibrosweep "
                            f"run, pid {first.proc.pid}, is writing this file); wait for it to "
                            "finish or choose another output with -o"), line
    finally:
        os.kill(first.proc.pid, signal.SIGCONT)
    assert first.finish() == 0, first.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.h5", "sweep.toml"]
    assert len(first.printed()) == TOTAL  # the first run stored every point
    data = read(output)
    assert (data["status"] != Status.PENDING).all()
    for name in COMPARED:
        np.testing.assert_array_equal(data[name], reference[name], err_msg=name)


#: A 100 x 100 grid: its result file takes a few tens of ms to lay out, the window in which
#: two runs that start together can both decide to create it.
WIDE = SWEEP.replace(f"amplitude = {AMPLITUDES!r}",
                     "amplitude = { start = 0.1, stop = 10.0, num = 100 }").replace(
    f"frequency = {FREQUENCIES!r}", "frequency = { start = 1.0, stop = 10.0, num = 100 }")
#: The CLI, imported first and started when a line arrives on stdin: two of them start
#: within a millisecond of each other (import times differ by seconds).
GO_CHILD = textwrap.dedent("""
    import sys
    from vibrosweep.cli import main
    print("ready", flush=True)
    sys.stdin.readline()
    main(sys.argv[1:], prog_name="vibrosweep")
""")


def test_two_runs_started_together_on_a_new_output_never_both_write(tmp_path):
    """Both start at the same moment on a file that does not exist yet: one creates it and
    computes, the other must refuse (the file lock). Each pair is stopped once both have said
    what they do (the "N already done" line, or the refusal); three pairs."""
    config = tmp_path / "wide.toml"
    config.write_text(WIDE)
    outcomes = []
    for attempt in range(3):
        output = tmp_path / f"out{attempt}.h5"
        procs = [subprocess.Popen([sys.executable, "-c", GO_CHILD, "run", str(config), "-o",
                                   str(output), "-j", "1"], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  start_new_session=True) for _ in range(2)]
        said = []
        try:
            for proc in procs:
                assert proc.stdout.readline() == "ready\n"
            for proc in procs:
                proc.stdin.write("go\n")
                proc.stdin.flush()
            for proc in procs:
                line = ""
                for line in proc.stderr:
                    if "already done" in line or line.startswith("Error"):
                        break
                said.append(line.strip())
        finally:
            for proc in procs:
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
                for pipe in (proc.stdin, proc.stdout, proc.stderr):
                    pipe.close()
        creators = sum(", 0 already done" in line for line in said)
        outcomes.append(creators)
        assert all("Traceback" not in line for line in said), said
        refused = [line for line in said if line.startswith("Error")]
        assert all("another vibrosweep run" in line for line in refused), said
        assert creators >= 1, said
    assert outcomes == [1, 1, 1], f"runs that created the file, per pair: {outcomes}"


# ------------------------------------------------------------------------ truncated, corrupted
@pytest.fixture(scope="module")
def finished(tmp_path_factory, reference):
    """A complete result file of the sweep (copied from a run into a module folder)."""
    folder = tmp_path_factory.mktemp("finished")
    config = folder / "sweep.toml"
    config.write_text(SWEEP)
    result = CliRunner().invoke(main, ["run", str(config), "-o", str(folder / "done.h5"), "-j",
                                       "1", "-q"], catch_exceptions=False)
    assert result.exit_code == 0
    return folder / "done.h5"


def _refused_on_resume(config, output):
    result = subprocess.run([str(VIBROSWEEP), "run", str(config), "-o", str(output), "-j", "1"],
                            capture_output=True, text=True, timeout=120)
    return result


@pytest.mark.parametrize("keep", [0.5, 0.9, 0.999], ids=["half", "90%", "last bytes cut"])
def test_a_truncated_file_is_refused_in_one_line_and_overwrite_recomputes(tmp_path, config,
                                                                          finished, reference,
                                                                          keep):
    output = tmp_path / "out.h5"
    shutil.copy(finished, output)
    with open(output, "r+b") as f:
        f.truncate(int(output.stat().st_size * keep))
    damaged = output.read_bytes()
    result = CliRunner().invoke(main, ["run", str(config), "-o", str(output), "-j", "1"],
                                catch_exceptions=False)
    assert result.exit_code == 2, result.output
    [line] = result.stderr.splitlines()
    assert line.startswith(f"Error: {output}: ") and "--overwrite" in line
    assert output.read_bytes() == damaged  # refused: left as it was for inspection
    if keep != 0.5:
        return  # one recomputation is enough
    again = CliRunner().invoke(main, ["run", str(config), "-o", str(output), "-j", "1", "-q",
                                      "--overwrite"], catch_exceptions=False)
    assert again.exit_code == 0, again.output
    data = read(output)
    for name in COMPARED:
        np.testing.assert_array_equal(data[name], reference[name], err_msg=name)


CORRUPT_CHILD = textwrap.dedent("""
    import json, random, shutil, sys
    from pathlib import Path
    from click.testing import CliRunner
    from vibrosweep.cli import main
    source, config, folder = map(Path, sys.argv[1:4])
    offsets = json.loads(sys.argv[4])
    report = []
    for offset in offsets:
        out = folder / f"c{offset}.h5"
        shutil.copy(source, out)
        with open(out, "r+b") as f:
            f.seek(offset)
            f.write(random.Random(offset).randbytes(64))
        r = CliRunner().invoke(main, ["run", str(config), "-o", str(out), "-j", "1", "-q"])
        report.append(dict(offset=offset, code=r.exit_code, stderr=r.stderr,
                           exception=None if r.exception is None or isinstance(
                               r.exception, SystemExit) else repr(r.exception)))
    print(json.dumps(report))
""")


def _metadata_offsets(path: Path) -> list[int]:
    """Offsets spread over the file's metadata (everything before the first dataset's data)."""
    with h5py.File(path, "r") as f:
        first_data = min(f[name].id.get_offset() for name in f
                         if isinstance(f[name], h5py.Dataset) and f[name].id.get_offset())
    return list(range(64, first_data - 64, max(64, (first_data - 128) // 24)))


def test_corrupted_metadata_is_refused_in_one_line_naming_the_file(tmp_path, config, finished):
    offsets = _metadata_offsets(finished)
    out = subprocess.run([sys.executable, "-c", CORRUPT_CHILD, str(finished), str(config),
                          str(tmp_path), json.dumps(offsets)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]  # no crash of the HDF5 library
    problems = []
    for trial in json.loads(out.stdout):
        lines = trial["stderr"].splitlines()
        if trial["exception"]:
            problems.append(f"offset {trial['offset']}: raised {trial['exception']}")
        elif trial["code"] == 2 and not (len(lines) == 1 and str(tmp_path) in lines[0]
                                         and "--overwrite" in lines[0]):
            problems.append(f"offset {trial['offset']}: {lines}")
        elif trial["code"] not in (0, 2):
            problems.append(f"offset {trial['offset']}: exit {trial['code']}")
    assert not problems, "\n".join(problems)


def test_a_status_byte_that_is_no_status_code_is_not_counted_as_finished(tmp_path, config,
                                                                        finished):
    output = tmp_path / "out.h5"
    shutil.copy(finished, output)
    with h5py.File(output, "r") as f:
        offset = f["status"].id.get_offset()
    with open(output, "r+b") as f:  # damage the raw bytes, not through HDF5
        f.seek(offset)
        f.write(b"\x7f" * 4)
    result = _refused_on_resume(config, output)
    assert "Traceback" not in result.stderr, result.stderr[-2000:]
    if result.returncode == 2:
        assert "--overwrite" in result.stderr.splitlines()[-1]
    else:  # resumed: the four damaged points were recomputed
        assert result.returncode == 0
        assert "4 to compute" in result.stderr


# --------------------------------------------------------------------------------- disk full
def _mount_tmpfs(mount: Path, size: str = "1m") -> None:
    """Mount a tmpfs of ``size`` at ``mount`` (needs root and a kernel that lets this process
    mount), or skip."""
    mount.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")


def _unmount(mount: Path) -> None:
    subprocess.run(["umount", "-l", str(mount)], capture_output=True)


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs at tmp_path/disk."""
    mount = tmp_path / "disk"
    _mount_tmpfs(mount)
    try:
        yield mount
    finally:
        _unmount(mount)


def _fill(mount: Path, leave: int) -> Path:
    """Fill the disk up to ``leave`` bytes free; returns the filler file."""
    filler = mount / "filler"
    stat = os.statvfs(mount)
    free = stat.f_bavail * stat.f_frsize
    with open(filler, "wb") as f:
        f.write(b"\0" * max(0, free - leave))
    return filler


@pytest.mark.parametrize("leave", [8 * 1024, 0], ids=["8 kB free", "nothing free"])
def test_a_full_disk_when_the_file_is_created_is_one_line_and_leaves_nothing(small_disk,
                                                                             config, leave):
    _fill(small_disk, leave=leave)  # the empty result file needs ~30 kB
    output = small_disk / "out.h5"
    result = subprocess.run([str(VIBROSWEEP), "run", str(config), "-o", str(output), "-j", "1"],
                            capture_output=True, text=True, timeout=120)
    assert sorted(p.name for p in small_disk.iterdir()) == ["filler"], "a half-made file"
    assert result.returncode == 2, result.stderr[-2000:]
    assert "Traceback" not in result.stderr
    [line] = result.stderr.splitlines()
    assert "No space left on device" in line and str(output) in line


HISTORIES = ("--set", "output.histories=raw", "--set", "output.raw_max_samples=2000")


@pytest.fixture(scope="module")
def disk_full_mid_run(tmp_path_factory):
    """A -j 2 run with raw histories (each point adds up to ~100 kB) on a 4 MiB tmpfs with
    300 kB free, until the disk is full: (config, output, the Run, its exit code, the workers
    seen, those alive 5 s after the parent ended, the filler)."""
    folder = tmp_path_factory.mktemp("disk_full")
    config = folder / "sweep.toml"
    config.write_text(SWEEP)
    mount = folder / "disk"
    _mount_tmpfs(mount, "4m")
    try:
        filler = _fill(mount, leave=300 * 1024)
        output = mount / "out.h5"
        run = Run(config, output, *HISTORIES, jobs=2)
        returncode, seen, alive = run.watch(grace=5.0)
        yield config, output, run, returncode, seen, alive, filler
    finally:
        _unmount(mount)


def test_a_full_disk_mid_run_keeps_the_finished_points_and_resumes_once_freed(
        disk_full_mid_run, reference):
    config, output, run, returncode, _, _, filler = disk_full_mid_run
    assert returncode != 0, "the disk never filled up: write longer histories"
    data = read(output)  # it opens
    done = data["status"] != Status.PENDING
    stored = {tuple(map(int, ij)) for ij in np.argwhere(done)}
    assert run.printed() <= stored and 0 < len(stored) < TOTAL
    for name in COMPARED:  # histories do not change the results
        np.testing.assert_array_equal(data[name][done], reference[name][done], err_msg=name)
    with h5py.File(output, "r") as f:  # every finished point has its history
        for i, j in stored:
            if not data["shared"][i, j]:
                assert len(f[f"histories/p{i}_{j}/time"]) > 0
    filler.unlink()  # space again
    assert_resumes(config, output, reference, stored, *HISTORIES)


def test_a_full_disk_mid_run_is_reported_in_one_clear_line(disk_full_mid_run):
    _, output, run, returncode, _, _, _ = disk_full_mid_run
    assert returncode in (1, 2), f"exit {returncode}"
    assert "Traceback" not in run.stderr, run.stderr[-2000:]
    last = run.stderr.strip().splitlines()[-1]
    assert "No space left" in last and str(output) in last


def test_no_worker_outlives_a_parent_that_failed(disk_full_mid_run):
    _, _, _, _, seen, alive, _ = disk_full_mid_run
    assert seen, "no worker was seen"
    assert not alive, f"{len(alive)} of {len(seen)} workers alive 5 s after the parent ended"
