"""``python -m latentpi_lite reproduce``: regenerate the paper's tables and figures into figures/.

Each stage is one function of :mod:`latentpi_lite.experiments` that writes its files (with
provenance) and returns their paths. Stages reuse the sweep runner's results cache, so a second
run with nothing changed only re-renders. Stages not yet built by the project are not listed:
``--help`` shows exactly the names this version can regenerate.
"""

from __future__ import annotations

import argparse
import inspect
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from latentpi_lite import config, provenance


def _stages() -> dict[str, Callable[..., list[Path]]]:
    """Stage name -> function(command=...) returning written paths, in run order."""
    from latentpi_lite import experiments, experiments_fetchpush, experiments_letters, experiments_ur5

    return {
        "notebook01": experiments.notebook01_figures,
        # FetchPush: the four tables share one results cache (a shared cell is one job);
        # table_2b also writes fetchpush_noise_curves.png
        "table_1a": experiments_fetchpush.table_1a,
        "table_1b": experiments_fetchpush.table_1b,
        "table_2a": experiments_fetchpush.table_2a,
        "table_2b": experiments_fetchpush.table_2b,
        "fig2": experiments_letters.fig2,
        # UR5e writes a, m, o, q (PI and P arms, one page each): figures/06_ur5_<letter>.html/.png
        "ur5": experiments_ur5.ur5_pages,
    }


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
    rep = commands.add_parser("reproduce", help="regenerate tables and figures into figures/")
    rep.add_argument("--profile", choices=("quick", "full"), default=None,
                     help="quick: minutes, small sizes (writes figures/quick/); full: the committed "
                          "results (writes figures/). Default: $LATENTPI_QUICK, else quick.")
    rep.add_argument("--only", default=None, metavar="NAMES",
                     help=f"comma-separated stages to run; valid: {', '.join(_stages())}")
    rep.add_argument("--jobs", type=int, default=1, metavar="N",
                     help="parallel worker processes for sweeps (joblib n_jobs; -1 = one per core)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.profile is not None:
        config.set_profile(args.profile)
    elif config.QUICK_ENV_VAR not in os.environ:
        config.set_profile("quick")  # a fresh clone's main job finishes in minutes
    if args.jobs == 0:
        parser.error("--jobs must be a non-zero int (-1 = one per core), got 0")
    stages = _stages()
    try:
        selected = parse_only(args.only, list(stages))
    except ValueError as error:
        parser.error(str(error))
    command = "python -m latentpi_lite " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"latentpi reproduce: profile={config.profile_name()}, stages={selected}, "
          f"output={config.figures_dir()}")
    timings: dict[str, float] = {}
    written: list[Path] = []
    run_start = time.perf_counter()
    for name in selected:
        start = time.perf_counter()
        stage = stages[name]
        accepts_jobs = "n_jobs" in inspect.signature(stage).parameters
        paths = stage(command=command, n_jobs=args.jobs) if accepts_jobs else stage(command=command)
        timings[name] = time.perf_counter() - start
        written += paths
        print(f"  {name}: {len(paths)} files in {timings[name]:.1f} s")
    total = time.perf_counter() - run_start
    record = provenance.provenance_record(command=command, wall_time_s=total,
                                          stage_wall_time_s={k: round(v, 3) for k, v in timings.items()},
                                          files=sorted(p.name for p in written))
    provenance.atomic_write_json(config.figures_dir() / "reproduce_run.provenance.json", record)
    print(f"done in {total:.1f} s; {len(written)} files in {config.figures_dir()}")
    return 0
