"""Command-line interface: parse, call the library, report. No physics here.

Exit codes: 0 done; 1 the run failed: with ``--fail-on failed`` (the default) some point ended
in a numerical failure (``solver_failure``, ``wall_time_limit`` or ``step_limit``), with
``--fail-on ill_conditioned`` also when some point is ill-conditioned, never with
``--fail-on never``, and also when writing the output failed mid-run (a full disk: every point
finished before is kept); 2 bad usage, config or backend, an output file that cannot be
created or is being written by another run; 130 interrupted (every point finished so far is
in the output file).
"""
from __future__ import annotations

import json
import math
import os
import sys
from collections import Counter
from contextlib import ExitStack
from dataclasses import asdict, replace
from pathlib import Path

import click
import numpy as np
from click.core import ParameterSource
from joblib.externals.loky.process_executor import TerminatedWorkerError

from . import __version__
from .config import ConfigError, config_fingerprint, load_config, resolved_json
from .models import model_specs
from .output import json_row, json_values, variable_attrs
from .solvers import HISTORY_COLUMNS
from .status import STATUS_MEANING, Status
from .store import Axis, ResultStore, StoreError, Variable, read_summary
from .sweep import (BACKENDS, BackendError, ExecutionOptions, execution_backend,
                    iter_outcome_chunks, plan_sweep, stop_workers, usable_cpus)

#: Statuses that make ``run`` exit with 1: the numbers are missing for a numerical reason.
FAILED = (Status.SOLVER_FAILURE, Status.WALL_TIME_LIMIT, Status.STEP_LIMIT)
#: ``--fail-on`` choices: what, beyond bad input, makes ``run`` exit with 1.
FAIL_ON = ("failed", "ill_conditioned", "never")


class BadInput(click.ClickException):
    """A config, option or output-file problem: one line, exit code 2."""

    exit_code = 2


def _echo_err(message: str, quiet: bool) -> None:
    if not quiet:
        click.echo(message, err=True)


def _axes(cfg):
    axes = [Axis("amplitude", np.asarray(cfg.amplitudes), "1",
                 "vibration amplitude X_b / delta_r"),
            Axis("frequency", np.asarray(cfg.frequencies), "1",
                 "vibration angular frequency 2 pi f / omega_n")]
    extra = []
    if cfg.units == "physical":
        extra = [("amplitude_um", "amplitude", np.asarray(cfg.amplitudes_physical), "um",
                  "vibration amplitude"),
                 ("frequency_Hz", "frequency", np.asarray(cfg.frequencies_physical), "Hz",
                  "vibration frequency")]
    return axes, extra


def _file_attrs(cfg) -> dict:
    attrs = {
        "title": "vibrosweep pull-off map",
        "vibrosweep_version": __version__,
        "config": resolved_json(cfg),
        "config_source": str(cfg.source),
        "units_of_config": cfg.units,
        "status_meanings": json.dumps({s.label: STATUS_MEANING[s] for s in Status}),
        "study_kind": cfg.study.kind,
        # space-separated, like CF's flag_meanings: the root's model first, then the groups
        "models": " ".join(spec.name for spec in model_specs(cfg.model, cfg.study, False)),
    }
    attrs["model_kind"] = attrs["models"].split()[0]
    if cfg.study.kind == "preload":
        attrs["title"] = "vibrosweep preload study"
    for name, value in asdict(cfg.params).items():
        attrs[f"dimensionless_{name}"] = float(value)
    attrs["dimensionless_vibration_on"] = float(cfg.protocol.vibration_on)
    attrs["dimensionless_unloading_start"] = float(cfg.protocol.unloading_start)
    if cfg.scales is not None:
        attrs["scale_radius_m"] = cfg.scales.radius
        attrs["scale_indentation_m"] = cfg.scales.indentation
        attrs["scale_force_N"] = cfg.scales.force
        attrs["scale_time_s"] = cfg.scales.time
    return attrs


def _derived_summary(cfg) -> str:
    p = cfg.params
    text = (f"dimensionless parameters: k={p.k:.6g} zeta={p.zeta:.6g} v0={p.v0:.6g} "
            f"alpha={p.alpha:.6g} preload={p.preload:.6g} rate={p.rate:.6g}; "
            f"vibration_on={cfg.protocol.vibration_on:.6g} "
            f"unloading_start={cfg.protocol.unloading_start:.6g}")
    if cfg.scales is not None:
        s = cfg.scales
        text += (f"\nscales: a_r={s.radius * 1e3:.6g} mm, delta_r={s.indentation * 1e6:.6g} um, "
                 f"F_r={s.force * 1e3:.6g} mN, 1/omega_n={s.time * 1e3:.6g} ms")
    return text


class _LazyGroup(click.Group):
    """A command group whose commands from other modules are imported only when one of them
    runs (click's documented lazy-loading pattern): ``fit`` pulls in scipy.optimize and
    scipy.stats, ``plot`` the figure code; ``vibrosweep run`` starts without them (measured:
    ``run --help`` 1.6 s before, most of it those imports)."""

    #: command name -> (module, attribute)
    lazy = {"fit": ("vibrosweep.cli_fit", "fit"), "synth": ("vibrosweep.cli_fit", "synth"),
            "plot": ("vibrosweep.cli_plot", "plot")}

    def list_commands(self, ctx):
        return sorted({*super().list_commands(ctx), *self.lazy})

    def get_command(self, ctx, name):
        if name in self.lazy and name not in self.commands:
            import importlib
            module, attribute = self.lazy[name]
            self.add_command(getattr(importlib.import_module(module), attribute), name)
        return super().get_command(ctx, name)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vibrosweep")
def main():
    """Pull-off maps of vibration-enhanced soft adhesive contacts (vibroadhesion)."""


@main.command()
@click.argument("config", type=click.Path(dir_okay=False, path_type=Path))
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="HDF5 output file [default: CONFIG's name with .h5, in the current folder].")
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=None,
              help="Worker processes [default: execution.jobs of the config, 2].")
@click.option("--backend", type=click.Choice(BACKENDS), default=None, envvar="VIBROSWEEP_BACKEND",
              help="Where the runs go: loky processes here, or a Dask cluster "
                   "[default: $VIBROSWEEP_BACKEND, else execution.backend, else loky].")
@click.option("--scheduler", metavar="ADDRESS", default=None, envvar="VIBROSWEEP_SCHEDULER",
              help="Address of a running dask.distributed scheduler (with --backend dask); "
                   "without one a LocalCluster of --jobs processes is started.")
@click.option("--set", "overrides", multiple=True, metavar="SECTION.KEY=VALUE",
              help="Override a config value (repeatable), e.g. --set solver.rtol=1e-8.")
@click.option("--json", "as_json", is_flag=True,
              help="Print one JSON object per grid point to stdout as points finish.")
@click.option("-q", "--quiet", is_flag=True, help="No progress bar and no messages on stderr.")
@click.option("--overwrite", is_flag=True,
              help="Replace the output file (another config's, or this one's progress) instead "
                   "of resuming it.")
@click.option("--dry-run", is_flag=True,
              help="Validate, print the resolved grid and the derived dimensionless parameters "
                   "(JSON with --json), compute nothing, write nothing.")
@click.option("--fail-on", type=click.Choice(FAIL_ON), default="failed", show_default=True,
              help="What makes the exit code 1: numerical failures, also ill-conditioned "
                   "points, or nothing.")
def run(config, output, jobs, backend, scheduler, overrides, as_json, quiet, overwrite, dry_run,
        fail_on):
    """Compute the pull-off map of CONFIG (TOML or YAML) into an HDF5 file.

    A finished point is stored at once; running the same command again after an
    interruption computes only the missing points.
    """
    try:
        cfg = load_config(config, overrides)
    except ConfigError as exc:
        raise BadInput(str(exc)) from None
    try:
        execution = ExecutionOptions(
            backend=backend or cfg.execution.backend, jobs=jobs or cfg.execution.jobs,
            scheduler=scheduler or cfg.execution.scheduler)
    except ValueError as exc:
        raise BadInput(f"{config}: execution: {exc}") from None
    execution = _checked_execution(execution, quiet)
    if dry_run:
        _dry_run(cfg, execution, as_json)
        return
    output = output or Path(Path(config).stem + ".h5")
    stack = ExitStack()
    try:  # the backend first: an unreachable scheduler must not leave an empty file behind
        n_jobs = stack.enter_context(execution_backend(execution))
    except BackendError as exc:
        raise BadInput(str(exc)) from None
    with stack:
        try:
            _run_into_store(cfg, output, overwrite, n_jobs, as_json, quiet, fail_on)
        except BaseException:  # a failed or interrupted run: its loky workers go now, not
            stop_workers()     # after the chunks queued to them (or loky's idle timeout)
            raise


def _checked_execution(execution, quiet):
    """The execution options ``run`` uses: a scheduler given without the Dask backend is bad
    usage, and more local workers than CPUs are capped (with a note on stderr).

    A scheduler given on the command line or in $VIBROSWEEP_SCHEDULER with another backend
    is an error rather than a hint to use Dask: the backend is chosen in one place (option,
    environment, config), and a typo in it must not send the work to a cluster, nor a
    forgotten address keep a run local unnoticed. One in the config is left unused when
    the backend is not dask (the command line may pick loky for one run).
    Capping (loky only): loky starts --jobs processes here, and more than the CPUs this
    process may use (its affinity) only compete for them. Dask is left alone: a remote
    cluster's size is not this machine's, and a LocalCluster's size is the user's choice.
    """
    ctx = click.get_current_context()
    given = ctx.get_parameter_source("scheduler")
    if (execution.scheduler and execution.backend != "dask"
            and given in (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)):
        where = ("--scheduler" if given is ParameterSource.COMMANDLINE
                 else "$VIBROSWEEP_SCHEDULER")
        raise BadInput(f"{where} {execution.scheduler}: is only used with the Dask "
                       f"backend, but the backend is {execution.backend!r}; add "
                       f"--backend dask, or drop {where}")
    cpus = usable_cpus()
    if execution.backend == "loky" and execution.jobs > cpus:
        _echo_err(f"note: -j {execution.jobs} is more than the {cpus} CPU(s) this run may use; "
                  f"using {cpus} worker(s)", quiet)
        execution = replace(execution, jobs=cpus)
    return execution


def _store_variables(spec) -> list[Variable]:
    return [Variable(v.name, v.dtype, v.units, v.long_name, variable_attrs(v))
            for v in spec.variables]


def _run_into_store(cfg, output, overwrite, n_jobs, as_json, quiet, fail_on):
    """Open (or resume) the output file and compute the points it lacks, for every model of
    the config (the first at the file's root, the others in groups named after them)."""
    physical = cfg.units == "physical"
    specs = model_specs(cfg.model, cfg.study, physical)
    by_name = {spec.name: spec for spec in specs}
    axes, extra = _axes(cfg)
    try:
        store = ResultStore.open(
            output, axes=axes, variables=_store_variables(specs[0]),
            fingerprint=config_fingerprint(cfg), attrs=_file_attrs(cfg), overwrite=overwrite,
            extra_coords=extra, groups={s.name: _store_variables(s) for s in specs[1:]},
            group_attrs={s.name: {"model_kind": s.name, "title": s.title} for s in specs[1:]})
    except StoreError as exc:
        raise BadInput(f"{exc} (use --overwrite to replace it, or -o for another file)") from None
    except OSError as exc:
        raise BadInput(str(exc)) from None

    options, history = cfg.solver, cfg.output
    history_attrs = ({name: {"units": u, "long_name": ln}
                      for name, u, ln in HISTORY_COLUMNS[history.histories]}
                     if history.histories != "none" else None)
    many = len(specs) > 1
    with store:
        views = {spec.name: store if k == 0 else store.group(spec.name)
                 for k, spec in enumerate(specs)}
        tasks, targets, n_done, n_total, stored = [], {}, 0, 0, {}
        for spec in specs:
            view = views[spec.name]
            done = view.done()
            plan = plan_sweep(cfg.amplitudes, cfg.frequencies, done, spec.name,
                              spec.shares_zero_amplitude)
            tasks.extend(plan.tasks)
            for target, source in plan.copies.items():
                targets.setdefault((spec.name, source), []).append(target)
            n_done += int(done.sum())
            n_total += done.size
            stored[spec.name] = (view.read(), done) if done.any() else (None, done)
        _echo_err(_derived_summary(cfg), quiet)
        if "high_frequency" in by_name and any(t.model == "high_frequency" for t in tasks):
            note = _high_frequency_cost_note(cfg)
            if note:
                _echo_err(note, quiet)
        models = f" x {len(specs)} models ({', '.join(by_name)})" if many else ""
        _echo_err(f"{output}: {n_total} grid points{models}, {n_done} already done, "
                  f"{len(tasks)} to compute on {n_jobs} worker(s)", quiet)

        def emit(points):
            """Store ``points`` [(model, i, j, values, outcome)] (one write per model), then
            print their JSON rows: a printed point is always in the file."""
            by_model: dict = {}
            for model, i, j, values, outcome in points:
                record = outcome.history if not values.get("shared") else None
                by_model.setdefault(model, []).append(
                    (i, j, values, record, history_attrs if record else None))
            for model, batch in by_model.items():
                views[model].write_points(batch)
            if not as_json:
                return
            for model, i, j, values, outcome in points:
                phys = ((cfg.amplitudes_physical[i], cfg.frequencies_physical[j])
                        if physical else None)
                row = json_row(cfg.amplitudes[i], cfg.frequencies[j], values, outcome, phys)
                if model != "full":
                    row.update({k: v for k, v in json_values(values).items() if k not in row})
                if many or model != "full":
                    row["model"] = model
                click.echo(json.dumps(row, allow_nan=False))

        def with_copies(model, source, values, outcome):
            """The point and the identical scenes that take its result."""
            return [(model, *source, values, outcome)] + [
                (model, i, j, {**values, "shared": 1}, outcome)
                for (i, j) in targets.get((model, source), ())]

        # copies whose source finished in an earlier run
        for (model, source) in targets:
            data, done = stored[model]
            if done[source]:
                values = {name: data[name][source].item() for name in data
                          if name in views[model].variables}
                emit(with_copies(model, source, values, _stored_result(values))[1:])

        from tqdm import tqdm
        bar = tqdm(total=len(tasks), disable=True if quiet else None, file=sys.stderr,
                   unit="pt", dynamic_ncols=True)
        try:
            for chunk in iter_outcome_chunks(tasks, by_name, cfg.params, cfg.protocol, options,
                                             history, cfg.scales, cfg.study, jobs=n_jobs):
                emit([point for task, outcome in chunk for point in with_copies(
                    task.model, (task.i, task.j), outcome.values, outcome)])
                bar.update(len(chunk))
        except TimeoutError as exc:  # joblib's Dask backend: no worker connected in time
            bar.close()
            raise click.ClickException(
                f"the execution backend gave up ({exc}); {int(store.done().sum())} of {n_total} "
                f"points are stored in {output}; start the workers, then run the same command "
                "again") from None
        except (OSError, RuntimeError) as exc:  # h5py write errors: a full disk, a lost mount
            bar.close()
            _write_failed(store, output, n_total, exc)
        except TerminatedWorkerError as exc:
            bar.close()
            raise click.ClickException(
                f"a worker process died ({str(exc).splitlines()[0][:160]}); "
                f"{int(store.done().sum())} of {n_total} points are stored in {output}; run the "
                "same command again to compute the rest") from None
        except KeyboardInterrupt:
            bar.close()
            finished = int(store.done().sum())
            click.echo(f"interrupted: {finished} of {n_total} points are stored in {output}; "
                       "run the same command again to compute the rest", err=True)
            sys.exit(130)
        bar.close()
        final = {name: view.read() for name, view in views.items()}
    # the exit code speaks for the whole file, points of earlier runs and every model included
    counts, n_ill, size = Counter(), 0, 0
    for name, data in final.items():
        model_counts = Counter(Status(int(code)) for code in data["status"].ravel()
                               if code != Status.PENDING)
        counts.update(model_counts)
        size += data["status"].size
        ill = int(data["ill_conditioned"].sum()) if "ill_conditioned" in data else 0
        n_ill += ill
        summary = ", ".join(f"{n} {s.label}" for s, n in sorted(model_counts.items()))
        label = f" [{name}]" if many else ""
        _echo_err(f"{output}{label}: {sum(model_counts.values())} of {data['status'].size} "
                  "points done" + (f" ({summary}; {ill} ill-conditioned)" if summary else ""),
                  quiet)
    failed = sum(counts[s] for s in FAILED)
    if fail_on != "never" and failed:
        click.echo(f"{failed} point(s) failed numerically "
                   f"({', '.join(s.label for s in FAILED)}): see the status variable in {output}",
                   err=True)
        sys.exit(1)
    if fail_on == "ill_conditioned" and n_ill:
        click.echo(f"{n_ill} point(s) are ill-conditioned: see ill_conditioned in {output}",
                   err=True)
        sys.exit(1)


#: Measured cost of the high-frequency model per vibration period (scipy LSODA, docs/models.md).
HIGH_FREQUENCY_SECONDS_PER_PERIOD = (0.005, 0.030)


def _high_frequency_cost_note(cfg) -> str | None:
    """A warning when the high-frequency model would integrate very many periods (it steps
    every cycle with scipy, 5-30 ms each): e.g. the rig's 60 s dwell is ~10^5 periods."""
    from .parameters import default_end_time
    span = default_end_time(cfg.params, cfg.protocol) - cfg.protocol.vibration_on
    periods = max(cfg.frequencies) * span / (2 * math.pi)
    if periods < 1e4:
        return None
    lo, hi = (periods * c for c in HIGH_FREQUENCY_SECONDS_PER_PERIOD)
    return (f"note: the high_frequency model integrates every vibration period (up to "
            f"{periods:.3g} per point here, {lo / 60:.3g}-{hi / 60:.3g} min per point at "
            f"5-30 ms each, up to solver.max_wall_seconds = {cfg.solver.max_wall_seconds:g} s); "
            "it is meant for short dimensionless scenes")


def _dry_run(cfg, execution, as_json: bool) -> None:
    """Print what ``run`` would compute."""
    specs = model_specs(cfg.model, cfg.study, cfg.units == "physical")
    runs = sum(len(plan_sweep(cfg.amplitudes, cfg.frequencies, None, s.name,
                              s.shares_zero_amplitude).tasks) for s in specs)
    summary = {
        "config": str(cfg.source), "units": cfg.units,
        "grid": {"amplitude": list(cfg.amplitudes), "frequency": list(cfg.frequencies)},
        "points": len(cfg.amplitudes) * len(cfg.frequencies), "runs": runs,
        "models": [s.name for s in specs], "study": asdict(cfg.study),
        "dimensionless_parameters": asdict(cfg.params),
        "protocol": {"vibration_on": cfg.protocol.vibration_on,
                     "unloading_start": cfg.protocol.unloading_start,
                     "t_end": cfg.protocol.t_end},
        "solver": asdict(cfg.solver), "output": asdict(cfg.output),
        "execution": asdict(execution),
    }
    if cfg.units == "physical":
        summary["grid"]["amplitude_um"] = list(cfg.amplitudes_physical)
        summary["grid"]["frequency_Hz"] = list(cfg.frequencies_physical)
        s = cfg.scales
        summary["scales"] = {"radius_m": s.radius, "indentation_m": s.indentation,
                             "force_N": s.force, "time_s": s.time}
    if as_json:
        click.echo(json.dumps(summary))
        return
    click.echo(_derived_summary(cfg))
    for key, unit in (("amplitude", ""), ("frequency", "")):
        values = summary["grid"][key]
        click.echo(f"{key}: {len(values)} values " + ", ".join(f"{v:.6g}" for v in values))
    if cfg.units == "physical":
        click.echo("amplitude_um: " + ", ".join(f"{v:g}" for v in cfg.amplitudes_physical))
        click.echo("frequency_Hz: " + ", ".join(f"{v:g}" for v in cfg.frequencies_physical))
    click.echo(f"study {cfg.study.kind}, models {', '.join(summary['models'])}")
    click.echo(f"{summary['points']} grid points, {summary['runs']} runs "
               f"(method {cfg.solver.method}, rtol {cfg.solver.rtol:g}), "
               f"backend {execution.backend} with {execution.jobs} worker(s)")


@main.command()
@click.argument("result", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="One JSON object on stdout.")
def info(result, as_json):
    """Print what the result file RESULT holds: config, grid, points per status, version."""
    try:
        summary = read_summary(result)
    except StoreError as exc:
        raise BadInput(str(exc)) from None
    attrs, status = summary["attrs"], summary["status"]
    counts = {s.label: int((status == s).sum()) for s in Status}
    ill = summary["ill_conditioned"]
    try:
        config = json.loads(attrs.get("config", "{}"))
    except json.JSONDecodeError:
        config = {}
    out = {
        "file": str(result), "vibrosweep_version": attrs.get("vibrosweep_version"),
        "config_source": attrs.get("config_source"), "units": attrs.get("units_of_config"),
        "grid": {name: values.tolist() for name, values in
                 {**summary["axes"], **summary["physical_axes"]}.items()},
        "points": int(status.size), "done": int((status != Status.PENDING).sum()),
        "status_counts": counts,
        "ill_conditioned": int(ill.sum()) if ill is not None else None,
        "dimensionless_parameters": {k[len("dimensionless_"):]: v for k, v in attrs.items()
                                     if k.startswith("dimensionless_")},
        "solver": config.get("solver"),
        "study": attrs.get("study_kind", "pull_off_map"),
        "models": {attrs.get("model_kind", "full"): counts,
                   **{name: {s.label: int((codes == s).sum()) for s in Status}
                      for name, codes in summary["group_status"].items()}},
    }
    if as_json:
        click.echo(json.dumps(out))
        return
    click.echo(f"{result}: vibrosweep {out['vibrosweep_version']}, config {out['config_source']}"
               f" ({out['units']})")
    for name, values in out["grid"].items():
        click.echo(f"  {name}: {len(values)} values, {min(values):.6g} .. {max(values):.6g}")
    click.echo(f"  {out['done']} of {out['points']} points done: "
               + ", ".join(f"{n} {label}" for label, n in counts.items() if n)
               + (f"; {out['ill_conditioned']} ill-conditioned" if ill is not None else ""))
    for name, model_counts in list(out["models"].items())[1:]:
        click.echo(f"  model {name}: " + ", ".join(f"{n} {label}" for label, n in
                                                   model_counts.items() if n))
    if out["solver"]:
        click.echo("  solver: " + ", ".join(f"{k}={v}" for k, v in out["solver"].items()))
    params = out["dimensionless_parameters"]
    click.echo("  dimensionless: " + " ".join(f"{k}={v:.6g}" for k, v in params.items()))


def _write_failed(store, output, n_total, exc) -> None:
    """Report a failed write of the output in one line and end the run with exit code 1.

    A refused point (a full disk, ``store.StoreFull``) left the file as it was: the usual
    ClickException, and the file is closed normally. If HDF5 itself failed half-way
    (``store.damaged``) its objects must never be freed, which has crashed the process with
    SIGSEGV: the workers are stopped, the message printed and the process ends with
    ``os._exit`` (the points flushed before the failure are in the file).
    """
    reason = getattr(exc, "strerror", None) or f"{type(exc).__name__}: {exc}"
    reason = " ".join(str(reason).split())  # HDF5's texts span lines
    if not store.damaged:
        finished = int(store.done().sum()) if _still_readable(store) else "?"
        raise click.ClickException(
            f"{output}: writing failed after {finished} of {n_total} points ({reason}); every "
            "finished point is kept; free space, then run the same command again to resume")
    stop_workers()
    store.close()  # releases the lock; does not touch HDF5 once damaged
    click.echo(f"Error: {output}: writing failed ({reason}); every point finished before it "
               "is kept; free space, then run the same command again to resume", err=True)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(1)


def _still_readable(store) -> bool:
    try:
        store.done()
        return True
    except Exception:
        return False


class _StoredResult:
    """The fields of a stored point that :func:`json_row` needs, for copies on resume."""

    def __init__(self, values):
        self.status = Status(int(values["status"]))
        self.message = "copied from an identical scene computed earlier"
        self.method = ""
        self.history = None


def _stored_result(values):
    return _StoredResult(values)
