"""``python -m latentpi_lite reproduce``: regenerate the paper's tables and figures into figures/.

The run context (:class:`latentpi_lite.context.RunContext`: profile, folders, jobs, backend) is
built once, here (:func:`_prepare_outputs`), and passed to every stage as a value. Each stage is one
function of :mod:`latentpi_lite.experiments`, ``stage(ctx) -> StageOutput``: it writes its files
(with provenance) and returns them with the sweep records it produced. The last stage,
``report``, receives those records (a producer that did not run in this invocation is read from
the results cache, computing nothing) and judges the paper's claims (:mod:`latentpi_lite.pipeline.report`).
Stages reuse the sweep runner's results cache, so a second run with nothing changed only
re-renders, an interrupted run resumes, and a changed setting re-runs only the jobs that carry it.

Sweeps run where ``--backend`` says (joblib: ``loky`` processes on this machine, ``dask`` on a
``dask.distributed`` cluster or a LocalCluster, ``ray`` through ``ray.util.joblib``); the stage
functions do not know: they pass the context's :meth:`~latentpi_lite.context.RunContext.sweep_args`
to every ``run_jobs`` call, and its ``job_log`` (a fresh list per stage) collects what each one
computed and read from the cache.

Every run updates ``figures/reproduce_run.provenance.json``: its own command, profile, commit,
machine and versions, and per stage the last run of that stage (wall time, jobs computed and
cached, files, when and at which commit), so a run with ``--only`` keeps the other stages' records.
When that file cannot be written (a full disk, no permission), the run still prints its summary,
then one line naming the file and why, and exits 1.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm

from latentpi_lite import config, provenance
from latentpi_lite.context import RunContext
from latentpi_lite.runner.jobs import utc_now

BACKENDS = ("loky", "dask", "ray")
RUN_PROVENANCE = "reproduce_run.provenance.json"


def stage_functions() -> dict[str, Callable[..., Any] | None]:
    """Stage name -> ``function(ctx) -> StageOutput``, in run order
    (``report`` is run by :func:`_run_report`: it receives the other stages' records)."""
    from latentpi_lite.experiments.fetchpush import calibration as fetchpush_noise_grid
    from latentpi_lite.experiments.fetchpush import table3 as fetchpush_table3
    from latentpi_lite.experiments.fetchpush import tables as fetchpush_tables
    from latentpi_lite.experiments.letters import figures as fig2_letters
    from latentpi_lite.experiments.teaching import notebook01 as notebook01
    from latentpi_lite.experiments.teaching import notebook02 as notebook02
    from latentpi_lite.experiments.teaching import notebook03 as notebook03
    from latentpi_lite.experiments.fetchpush import study_report as training_study_report
    from latentpi_lite.experiments.ur5 import pages as ur5_pages

    return {
        "notebook01": notebook01.notebook01_figures,
        # notebook 02's point mass: a latent P and a latent PI model trained, figures/02_*.png
        "notebook02": notebook02.notebook02_figures,
        # notebook 03's FetchPush demonstrations (the cached training file), figures/03_*.png
        "notebook03": notebook03.notebook03_figures,
        # FetchPush training study: data size by BC, the action weight, success against updates;
        # figures/convergence.{csv,png,md}
        "convergence": training_study_report.convergence,
        # the observation-noise grid calibrated on BC alone (figures/fetchpush_noise_grid.{md,csv});
        # the grid the tables use is calibration data (latentpi_lite/data/calibration.json), written
        # only by calibration.calibrate (--calibrate), never by this stage
        "noise_grid": fetchpush_noise_grid.noise_grid,
        # FetchPush: the four tables share one results cache (a shared cell is one job);
        # table_2b also writes fetchpush_noise_curves.png
        "table_1a": fetchpush_tables.table_1a,
        "table_1b": fetchpush_tables.table_1b,
        "table_2a": fetchpush_tables.table_2a,
        "table_2b": fetchpush_tables.table_2b,
        # beyond the paper: success under actuation bias, its drift and a sensor offset (Table Ib's
        # 100 % models, evaluated by the same jobs)
        "table_3": fetchpush_table3.table_3,
        # Fig. 2 (and notebook 05's figures 05_*.png); its jobs keep the models the UR5 stage deploys
        "fig2": fig2_letters.fig2,
        # UR5e writes a, m, o, q (PI and P arms, one page each): figures/06_ur5_<letter>.html/.png
        "ur5": ur5_pages.ur5_pages,
        # figures/report.md: every cell beside the paper's, the five claims judged, time per stage
        "report": None,
    }


def _complete_records(jobs: Sequence[Any], produced: dict[str, dict], check_result, results_dir: Path) -> list[dict]:
    """The records of ``jobs``: those this run's stages produced, the rest read from the cache under
    ``results_dir`` (:func:`latentpi_lite.runner.sweep.cached_records`: computing nothing; missing ones raise)."""
    from latentpi_lite.runner import sweep
    from latentpi_lite.runner.jobs import job_key

    keys = [job_key(job) for job in jobs]
    missing = [job for job, key in zip(jobs, keys) if key not in produced]
    cached = {record["key"]: record
              for record in sweep.cached_records(missing, results_dir, check_result=check_result)}
    return [produced.get(key) or cached[key] for key in keys]


def _run_report(ctx: RunContext, produced: dict[str, dict[str, dict]], stage_runs: dict[str, dict]) -> Any:
    """The ``report`` stage: hand the FetchPush and Fig. 2 records (and the stage runs) to the report."""
    from latentpi_lite.experiments.fetchpush import table3 as fetchpush_table3
    from latentpi_lite.experiments.fetchpush import tables as fetchpush_tables
    from latentpi_lite.experiments.fetchpush import settings as fs
    from latentpi_lite.experiments.fetchpush import job as fj
    from latentpi_lite.experiments.letters import figures as fig2_letters
    from latentpi_lite.experiments.letters import settings as letters_settings
    from latentpi_lite.experiments.letters import job as letters_job
    from latentpi_lite.experiments.stage import StageOutput
    from latentpi_lite.pipeline import report
    from latentpi_lite.runner import sweep

    fetchpush_settings = fs.sweep_settings(ctx.profile)
    letter_settings = letters_settings.fig2_settings(ctx.profile)
    fetchpush_records = _complete_records(fetchpush_tables.table_jobs(fetchpush_settings, ctx.results_dir),
                                          produced.get(fetchpush_tables.EXPERIMENT, {}),
                                          fj.check_fetchpush_result, ctx.results_dir)
    # Table III's models (more seeds than Tables I-II's cells, whose first seeds they share): without
    # every one of them (table_3 not run), claim 6 is judged from the seeds the tables hold
    try:
        disturbance_records = _complete_records(fetchpush_table3.table_3_jobs(fetchpush_settings, ctx.results_dir),
                                                produced.get(fetchpush_tables.EXPERIMENT, {}),
                                                fj.check_fetchpush_result, ctx.results_dir)
    except sweep.MissingResultsError as error:
        warnings.warn(f"claim 6 judged from Tables I-II's seeds only (Table III incomplete: {error})", stacklevel=2)
        disturbance_records = []
    letter_records = _complete_records(fig2_letters.fig2_jobs(letter_settings, fig2_letters.letters_data_file(ctx)),
                                       produced.get(letters_job.EXPERIMENT, {}), letters_job.check_letter_result,
                                       ctx.results_dir)
    files = report.write_report(fetchpush_records, letter_records, fetchpush_settings, letter_settings,
                                in_stage_order(stage_runs), ctx, disturbance_records=disturbance_records)
    return StageOutput(files)


def parse_only(value: str | None, valid: Sequence[str]) -> list[str]:
    """``"a,b"`` -> ``["a", "b"]`` in run order; unknown names raise with the valid list."""
    if value is None:
        return list(valid)
    names = [name.strip() for name in value.split(",") if name.strip()]
    unknown = [name for name in names if name not in valid]
    if unknown or not names:
        raise ValueError(f"--only {value!r}: unknown name(s) {unknown}; valid names: {', '.join(valid)}")
    return [name for name in valid if name in names]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m latentpi_lite", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    rep = commands.add_parser(
        "reproduce", help="regenerate tables and figures into figures/",
        description="Regenerate the paper's tables and figures (and figures/report.md) into figures/.",
        epilog="Examples: `python -m latentpi_lite reproduce` (quick, minutes); "
               "`python -m latentpi_lite reproduce --profile full --jobs 2` (the committed results); "
               "`python -m latentpi_lite reproduce --profile full --backend dask "
               "--scheduler-address tcp://head:8786 --jobs -1` (a Dask cluster).")
    rep.add_argument("--profile", choices=config.PROFILE_NAMES, default=None,
                     help="quick: minutes, small sizes (writes figures/quick/); full: the committed "
                          "results, about an hour on 2 cores (writes figures/); paper: the training "
                          "study's plateau budget, hours (writes figures/paper/). Default: "
                          "$LATENTPI_PROFILE, else $LATENTPI_QUICK (1 quick, 0 full), else quick.")
    rep.add_argument("--only", default=None, metavar="NAMES",
                     help=f"comma-separated stages to run; valid: {', '.join(stage_functions())}")
    rep.add_argument("--jobs", type=int, default=1, metavar="N",
                     help="parallel sweep jobs (joblib n_jobs; -1 = one per core or cluster worker)")
    rep.add_argument("--backend", choices=BACKENDS, default="loky",
                     help="where sweep jobs run: loky = processes on this machine (default); dask = "
                          "a dask.distributed cluster (--scheduler-address) or else a LocalCluster of "
                          "--jobs workers; ray = a Ray cluster (ray.init(address)). dask and ray are "
                          "extras: pip install -e '.[dask]' / '.[ray]'")
    rep.add_argument("--scheduler-address", default=None, metavar="ADDRESS",
                     help="dask: the scheduler, e.g. tcp://head:8786; ray: the cluster address "
                          "(e.g. auto). Default: a local cluster")
    rep.add_argument("--results", default=None, metavar="DIR",
                     help=f"the results cache (one JSON per job); default results/<profile>/ "
                          f"(${config.RESULTS_ENV_VAR}). On a cluster: a folder every worker can write")
    code = commands.add_parser(
        "code-versions", help="is each experiment's code the registered one (else its jobs recompute)?",
        description="Say, per experiment, whether the code that computes its jobs is the one registered "
                    "under its CODE_VERSION (then cached records are used), or which modules changed "
                    "(then its jobs are keyed by the source and computed afresh).")
    code.add_argument("--register", action="store_true",
                      help="record the current code under each experiment's CODE_VERSION: bump CODE_VERSION "
                           "first if the change alters results; without a bump only when the committed "
                           "tables re-render byte-identical")
    return parser


def code_experiments() -> dict[str, tuple[int, tuple[str, ...]]]:
    """Experiment (results folder) -> (its ``CODE_VERSION``, the modules whose code computes its jobs)."""
    from latentpi_lite.experiments.fetchpush import table3 as fetchpush_table3
    from latentpi_lite.experiments.fetchpush import tables as fetchpush_tables
    from latentpi_lite.experiments.letters import figures as fig2_letters
    from latentpi_lite.experiments.letters import job as letters_job
    from latentpi_lite.experiments.fetchpush import study as training_study

    return {fetchpush_tables.EXPERIMENT: (fetchpush_tables.CODE_VERSION, fetchpush_tables.CODE_ROOTS),
            fetchpush_table3.REFERENCE_EXPERIMENT: (fetchpush_tables.CODE_VERSION,
                                                    fetchpush_table3.REFERENCE_CODE_ROOTS),
            training_study.EXPERIMENT: (training_study.CODE_VERSION, training_study.CODE_ROOTS),
            letters_job.EXPERIMENT: (fig2_letters.CODE_VERSION, fig2_letters.CODE_ROOTS)}


def _code_versions_command(args: argparse.Namespace) -> int:
    """``code-versions [--register]``: print each experiment's status; 0 if all registered (or now registered)."""
    from latentpi_lite.runner import code_versions

    experiments = code_experiments()
    if args.register:
        print(f"registered in {code_versions.register(experiments)}")
    lines = code_versions.status(experiments)
    print("\n".join(lines))
    return 0 if all("NOT registered" not in line for line in lines) else 1


#: Memory one local sweep worker may take (GB): FetchPush training and evaluation peak near 0.5 GB.
WORKER_MEMORY_GB = 0.6


def max_local_jobs() -> int:
    """The most parallel local jobs this machine holds: its cores (those this process may use), and
    the available memory at :data:`WORKER_MEMORY_GB` per worker, at least 1."""
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    try:
        with open("/proc/meminfo", encoding="ascii") as meminfo:
            available_kb = next(int(line.split()[1]) for line in meminfo if line.startswith("MemAvailable:"))
        by_memory = int(available_kb / 1e6 / WORKER_MEMORY_GB)
    except (OSError, StopIteration, ValueError, IndexError):
        by_memory = cores
    return max(1, min(cores, by_memory))


def _check_backend(backend: str) -> str | None:
    """Why ``backend`` cannot run here (its optional package missing), or None."""
    import importlib.util

    needs = {"dask": ("dask", "distributed"), "ray": ("ray",)}.get(backend, ())
    missing = [name for name in needs if importlib.util.find_spec(name) is None]
    if missing:
        return (f"--backend {backend} needs {' and '.join(missing)}, which is not installed: "
                f"pip install -e '.[{backend}]', or use --backend loky")
    return None


def _usage_errors(args: argparse.Namespace) -> str | None:
    """The first problem with the command line or the environment (one line), before any stage runs."""
    if args.jobs == 0:
        return "--jobs must be a non-zero int (-1 = one per core), got 0"
    if args.jobs < -1:
        return f"--jobs must be -1 (one per core) or a positive int, got {args.jobs}"
    local = args.backend == "loky" or (args.backend == "dask" and not args.scheduler_address)
    if local and args.jobs > max_local_jobs():
        return (f"--jobs {args.jobs}: this machine holds at most {max_local_jobs()} parallel jobs "
                f"({os.cpu_count()} cores, about {WORKER_MEMORY_GB} GB per job); use a smaller --jobs or -1")
    if args.scheduler_address and args.backend == "loky":
        return "--scheduler-address needs --backend dask or ray"
    return _check_backend(args.backend)


def in_stage_order(stages: dict[str, Any]) -> dict[str, Any]:
    """``stages`` (name -> anything) in run order (JSON files sort their keys)."""
    order = list(stage_functions())
    return dict(sorted(stages.items(), key=lambda item: order.index(item[0]) if item[0] in order else len(order)))


def read_run_provenance(figures_dir: Path) -> dict[str, Any]:
    """The last ``reproduce_run.provenance.json`` in ``figures_dir`` ({} if none or unreadable: it is rewritten)."""
    path = Path(figures_dir) / RUN_PROVENANCE
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(record, dict):
        return {}
    if "stages" not in record and isinstance(record.get("stage_wall_time_s"), dict):
        # A record of the first format (one run, wall time per stage only): keep its stages.
        record["stages"] = {name: {"wall_time_s": seconds, "jobs_computed": None, "jobs_cached": None,
                                   "files": [], "finished_utc": record.get("date_utc"),
                                   "git_commit": (record.get("git") or {}).get("commit"),
                                   "profile": record.get("profile")}
                            for name, seconds in record["stage_wall_time_s"].items()}
    return record


def _write_run_provenance(ctx: RunContext, run_wall_time_s: float, this_run: dict[str, dict]) -> Path:
    previous = read_run_provenance(ctx.figures_dir)
    stages = dict(previous.get("stages", {})) if isinstance(previous.get("stages"), dict) else {}
    stages.update(this_run)
    record = provenance.provenance_record(command=ctx.command, wall_time_s=run_wall_time_s,
                                          stages_run=list(this_run), stages=stages, profile=ctx.profile)
    return provenance.atomic_write_json(ctx.figures_dir / RUN_PROVENANCE, record)


def _summary_table(this_run: dict[str, dict]) -> str:
    lines = [f"{'stage':<11} {'status':<8} {'files':>5} {'computed':>8} {'cached':>6} {'wall s':>8}"]
    for name, entry in this_run.items():
        computed = "-" if entry["jobs_computed"] is None else entry["jobs_computed"]
        cached = "-" if entry["jobs_cached"] is None else entry["jobs_cached"]
        lines.append(f"{name:<11} {entry['status']:<8} {len(entry['files']):>5} {computed:>8} {cached:>6} "
                     f"{entry['wall_time_s']:>8.1f}")
    for name, entry in this_run.items():
        for text in entry["warnings"]:
            lines.append(f"warning ({name}): {text}")
        if entry["error"]:
            lines.append(f"FAILED ({name}): {entry['error']}")
    return "\n".join(lines)


def _run_stage(stage: Callable[[], Any]) -> tuple[Any, list[str], str | None]:
    """Run one stage: ``(StageOutput or None, warnings, error)``. The package's own warnings (e.g. no browser for
    the UR5 stills) are collected for the final summary, each said once there; an exception becomes
    ``error`` (its traceback is printed) so that the stages after it still run."""
    caught: list[str] = []

    def show(message, category, filename, lineno, file=None, line=None):
        if category.__module__.startswith("latentpi_lite"):
            if str(message) not in caught:
                caught.append(str(message))
        else:
            original_show(message, category, filename, lineno, file, line)

    original_show = warnings.showwarning
    try:
        with warnings.catch_warnings():
            warnings.showwarning = show
            output = stage()
    except Exception as error:      # noqa: BLE001 -- reported in the summary; the exit code says it
        traceback.print_exc()
        return None, caught, f"{type(error).__name__}: {error}"
    return output, caught, None


def _prepare_outputs(args: argparse.Namespace, parser: argparse.ArgumentParser, profile: str,
                     command: str | None = None) -> RunContext:
    """The run context (built once, here): resolve and probe every output folder before any work
    (one clear error, then exit 2). ``--profile full`` and ``paper`` write the committed figures
    (:data:`config.COMMITTED_FIGURES_DIR`) unless ``$LATENTPI_FIGURES_DIR`` names another folder."""
    try:
        results = None
        if args.results is not None:
            if not str(args.results).strip():
                raise ValueError("--results: an empty path is not a folder (omit it for results/<profile>/)")
            results = config.check_writable(Path(args.results).expanduser(), "--results").resolve()
        committed = None
        if profile in ("full", "paper"):
            committed = config.COMMITTED_FIGURES_DIR if profile == "full" else config.COMMITTED_FIGURES_DIR / "paper"
        ctx = RunContext.from_environment(profile=profile, results_dir=results, default_figures_dir=committed,
                                          command=command, n_jobs=args.jobs, backend=args.backend,
                                          scheduler_address=args.scheduler_address)
        config.check_writable(ctx.figures_dir, f"the figures folder (${config.FIGURES_ENV_VAR})")
        config.check_writable(ctx.results_dir,
                              "--results" if args.results is not None else f"the results cache (${config.RESULTS_ENV_VAR})")
    except ValueError as error:
        parser.error(str(error))
    return ctx


def main(argv: Sequence[str] | None = None) -> int:
    """Run the selected stages in order; 0 if every stage succeeded, 1 if any failed (each failure
    is in the final summary, and the stages after a failed one still run)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "code-versions":
        return _code_versions_command(args)
    ctx, selected = _resolve_run(args, parser, argv)
    print(f"latentpi reproduce: profile={ctx.profile}, stages={selected}, "
          f"backend={args.backend}, jobs={args.jobs}, output={ctx.figures_dir}, "
          f"results={ctx.results_dir}")
    stages = stage_functions()
    this_run: dict[str, dict] = {}
    produced: dict[str, dict[str, dict]] = {}      # experiment -> key -> record, from this run's stages
    run_start = time.perf_counter()
    bar = tqdm(selected, desc="reproduce", unit="stage")
    for name in bar:
        bar.set_postfix_str(name)
        stage_ctx = ctx.replace(job_log=[])          # what this stage's sweeps computed and read
        if name == "report":
            stage_runs = _stage_runs_so_far(ctx, time.perf_counter() - run_start, this_run)
            run = lambda: _run_report(stage_ctx, produced, stage_runs)  # noqa: E731
        else:
            run = lambda: stages[name](stage_ctx)  # noqa: E731
        this_run[name] = _run_and_record(run, stage_ctx, produced)
        _say_stage(name, this_run[name])
    bar.close()
    return _finish(ctx, this_run, time.perf_counter() - run_start)


def _resolve_run(args: argparse.Namespace, parser: argparse.ArgumentParser,
                 argv: Sequence[str] | None) -> tuple[RunContext, list[str]]:
    """The run context and the selected stages, or a usage error (exit 2) naming the problem.

    The one place the profile is resolved: ``--profile``, else ``$LATENTPI_PROFILE`` /
    ``$LATENTPI_QUICK``, else quick. It is passed to every stage in the run context; the jobs carry
    it to the workers. A bad environment value is a usage error, like a bad option."""
    try:
        profile = args.profile if args.profile is not None else RunContext.from_environment().profile
    except ValueError as error:
        parser.error(str(error))
    problem = _usage_errors(args)
    if problem:
        parser.error(problem)
    try:
        selected = parse_only(args.only, list(stage_functions()))
    except ValueError as error:
        parser.error(str(error))
    command = "python -m latentpi_lite " + " ".join(argv if argv is not None else sys.argv[1:])
    return _prepare_outputs(args, parser, profile, command), selected


def _stage_runs_so_far(ctx: RunContext, wall_time_s: float, this_run: dict[str, dict]) -> dict[str, dict]:
    """What the report reads of the stages: the run record written now, with earlier runs' stages
    (if it cannot be written, the final write tries again and says so after the summary)."""
    try:
        _write_run_provenance(ctx, wall_time_s, this_run)
        return dict(read_run_provenance(ctx.figures_dir).get("stages", {}))
    except OSError:
        return dict(read_run_provenance(ctx.figures_dir).get("stages", {}), **this_run)


def _run_and_record(run: Callable[[], Any], stage_ctx: RunContext, produced: dict[str, dict[str, dict]]) -> dict:
    """Run one stage (SIGTERM / Ctrl-C stop its workers), add its records to ``produced``, and return
    its entry of the run record: status, error, warnings, wall time, jobs computed and cached
    (from ``stage_ctx.job_log``; None for a stage without sweeps), files, when, commit, options."""
    from latentpi_lite.runner.backends import stop_workers_on_interrupt

    start = time.perf_counter()
    with stop_workers_on_interrupt():
        output, stage_warnings, error = _run_stage(run)
    log = stage_ctx.job_log
    paths = [] if output is None else output.files
    for experiment, records in ({} if output is None else output.records).items():
        produced.setdefault(experiment, {}).update((record["key"], record) for record in records)
    return {
        "status": "failed" if error else ("warning" if stage_warnings else "ok"),
        "error": error,
        "warnings": stage_warnings,
        "wall_time_s": round(time.perf_counter() - start, 3),
        "jobs_computed": sum(results.n_computed for results in log) if log else None,
        "jobs_cached": sum(results.n_cached for results in log) if log else None,
        "files": sorted(Path(path).name for path in paths),
        "finished_utc": utc_now(),
        "git_commit": provenance.git_commit().get("commit"),
        "profile": stage_ctx.profile,
        "backend": stage_ctx.backend,
        "n_jobs": stage_ctx.n_jobs,
    }


def _say_stage(name: str, entry: dict) -> None:
    """One line per finished stage under the progress bar."""
    jobs = "" if entry["jobs_computed"] is None else \
        f" ({entry['jobs_computed']} jobs computed, {entry['jobs_cached']} cached)"
    tqdm.write(f"  {name}: " + (f"FAILED after {entry['wall_time_s']:.1f} s ({entry['error']})" if entry["error"] else
               f"{len(entry['files'])} files in {entry['wall_time_s']:.1f} s") + jobs
               + (f"; {len(entry['warnings'])} warning(s), in the summary below" if entry["warnings"] else ""))


def _finish(ctx: RunContext, this_run: dict[str, dict], total: float) -> int:
    """Write the run record, print the summary (and, if the record could not be written, one line
    saying why); the exit code: 1 if a stage failed or the record was not written, else 0."""
    try:
        _write_run_provenance(ctx, total, this_run)
        not_written = None
    except OSError as error:        # e.g. a full disk: the summary is still printed, then the error
        not_written = error
    print(_summary_table(this_run))
    n_files = sum(len(entry["files"]) for entry in this_run.values())
    failed = [name for name, entry in this_run.items() if entry["error"]]
    print(f"done in {total:.1f} s; {n_files} files in {ctx.figures_dir}"
          + (f"; FAILED stages: {', '.join(failed)}" if failed else ""))
    if not_written is not None:
        reason = not_written.strerror or str(not_written)
        print(f"ERROR: could not write the run record {ctx.figures_dir / RUN_PROVENANCE}: {reason}",
              file=sys.stderr)
        return 1
    return 1 if failed else 0
