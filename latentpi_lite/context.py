"""The run context: the profile, the output and cache folders, and how sweeps run, as one value.

An entry point builds it once — ``reproduce`` (:func:`latentpi_lite.pipeline.reproduce.main`) or
a notebook's first cell, both with :meth:`RunContext.from_environment` — and passes it down to
every stage (``stage(ctx)``). :meth:`RunContext.from_environment` is the package's one reader of
the run-state environment variables (``LATENTPI_PROFILE``, ``LATENTPI_QUICK``,
``LATENTPI_FIGURES_DIR``, ``LATENTPI_RESULTS_DIR``); an explicit argument wins over its variable.
See ``docs/decisions.md``, "Run context (issue 23)".
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any, Mapping

from latentpi_lite import config, provenance
from latentpi_lite import validate


@dataclasses.dataclass(frozen=True)
class RunContext:
    """What a run is: ``profile`` (one of :data:`config.PROFILE_NAMES`), where figures and tables go
    (``figures_dir``) and where job records are cached (``results_dir``), the command line that
    started it (for provenance), and how sweeps run (``n_jobs``, ``backend``, ``scheduler_address``:
    :func:`latentpi_lite.runner.sweep.run_jobs`'s arguments, :meth:`sweep_args`). ``job_log``: a
    list each sweep run with :meth:`sweep_args` appends its results to (``reproduce`` gives each
    stage a fresh one to count the jobs it computed), or None. Files are written through
    :meth:`write_text` / :meth:`save_figure`: into ``figures_dir``, with provenance naming the
    command and the profile. Where this machine keeps what the tasks read: ``letters_file`` (a
    Character Trajectories ``.mat``, or a folder holding one, given explicitly; None: the
    package's known places), ``cache_home`` (the user's cache root, under which the official
    letter file is downloaded; None: ``~/.cache``), ``chromium`` (a browser for the UR5 stills;
    None: searched on ``PATH``)."""

    profile: str
    figures_dir: Path
    results_dir: Path
    command: str | None = None
    n_jobs: int = 1
    backend: str = "loky"
    scheduler_address: str | None = None
    letters_file: Path | None = None
    cache_home: Path | None = None
    chromium: Path | None = None
    job_log: list | None = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if self.profile not in config.PROFILE_NAMES:
            raise ValueError(f"profile {self.profile!r}: expected one of {', '.join(config.PROFILE_NAMES)}")
        if not validate.is_int(self.n_jobs) or self.n_jobs == 0:
            raise ValueError(f"n_jobs must be a non-zero int (-1 = all cores), got {self.n_jobs!r}")
        if not isinstance(self.backend, str) or not self.backend:
            raise ValueError(f"backend must be a joblib backend name, got {self.backend!r}")
        object.__setattr__(self, "figures_dir", Path(self.figures_dir))
        object.__setattr__(self, "results_dir", Path(self.results_dir))
        for name in ("letters_file", "cache_home", "chromium"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, Path(getattr(self, name)).expanduser())
        if self.job_log is not None and not isinstance(self.job_log, list):
            raise ValueError(f"job_log must be a list or None, got {self.job_log!r}")

    @property
    def is_quick(self) -> bool:
        return self.profile == "quick"

    def replace(self, **changes) -> "RunContext":
        """A copy with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def sweep_args(self, **overrides: Any) -> dict[str, Any]:
        """The keyword arguments of :func:`latentpi_lite.runner.sweep.run_jobs` this run gives every
        sweep (``results_dir``, ``n_jobs``, ``backend``, ``scheduler_address``, ``log``), with
        ``overrides`` (e.g. ``n_jobs=1`` for a one-job sweep)."""
        return {"results_dir": self.results_dir, "n_jobs": self.n_jobs, "backend": self.backend,
                "scheduler_address": self.scheduler_address, "log": self.job_log} | overrides

    def provenance_args(self) -> dict[str, Any]:
        """``{"command", "profile"}`` of this run, for :mod:`latentpi_lite.provenance`'s writers."""
        return {"command": self.command, "profile": self.profile}

    def write_text(self, name: str, text: str, wall_time_s: float | None = None, **extra: Any) -> Path:
        """Write ``figures_dir/name`` atomically, with provenance beside it (``extra`` goes into it);
        returns the path."""
        if Path(name).name != name:
            raise ValueError(f"file name must be a bare file name, got {name!r}")
        path = provenance.atomic_write_text(self.figures_dir / name, text)
        provenance.write_provenance(path, wall_time_s=wall_time_s, **self.provenance_args(), **extra)
        return path

    def save_figure(self, figure, name: str, wall_time_s: float | None = None, **extra: Any) -> Path:
        """Save a matplotlib ``figure`` as ``figures_dir/name`` with provenance
        (:func:`latentpi_lite.provenance.save_figure`); returns the path."""
        return provenance.save_figure(figure, name, self.figures_dir, wall_time_s=wall_time_s,
                                      **self.provenance_args(), **extra)

    @classmethod
    def from_environment(cls, profile: str | None = None, figures_dir: str | os.PathLike | None = None,
                         results_dir: str | os.PathLike | None = None, command: str | None = None,
                         n_jobs: int = 1, backend: str = "loky", scheduler_address: str | None = None,
                         default_figures_dir: str | os.PathLike | None = None,
                         environ: Mapping[str, str] | None = None) -> "RunContext":
        """The context of a run started here: each argument given wins; otherwise its variable.

        ``profile``: else ``$LATENTPI_PROFILE``, else ``$LATENTPI_QUICK`` (unset or ``1``: quick,
        ``0``: full). ``figures_dir``: else ``$LATENTPI_FIGURES_DIR``, else ``default_figures_dir``,
        else ``figures/<profile>/`` (git-ignored for quick and full, so that notebooks never
        overwrite the committed results). ``results_dir``: else ``$LATENTPI_RESULTS_DIR``, else
        ``results/<profile>/``. Both folders are created. ``letters_file``: ``$LATENTPI_LETTERS_PATH``;
        ``cache_home``: ``$XDG_CACHE_HOME``; ``chromium``: ``$LATENTPI_CHROMIUM`` (each None when unset
        or empty). ``environ`` (default ``os.environ``) is read here and nowhere else in the package.
        """
        env = os.environ if environ is None else environ
        if profile is None:
            named = env.get(config.PROFILE_ENV_VAR, "").strip().lower()
            if named:
                if named not in config.PROFILE_NAMES:
                    raise ValueError(f"{config.PROFILE_ENV_VAR}={named!r}: use one of {', '.join(config.PROFILE_NAMES)}")
                profile = named
            else:
                value = env.get(config.QUICK_ENV_VAR, "").strip().lower()
                if value in ("", "1", "true", "yes"):
                    profile = "quick"
                elif value in ("0", "false", "no"):
                    profile = "full"
                else:
                    raise ValueError(f"{config.QUICK_ENV_VAR}={value!r}: use 1 (quick profile) or 0 (full profile)")
        if profile not in config.PROFILE_NAMES:
            raise ValueError(f"profile {profile!r}: expected one of {', '.join(config.PROFILE_NAMES)}")

        def folder(given, what: str, variable: str, default: Path) -> Path:
            if given is not None:
                return config.ensure_dir(Path(given).expanduser(), what)
            override = env.get(variable)
            if override is not None and not override.strip():
                raise ValueError(f"${variable} is set but empty: unset it or give a folder")
            if override is not None:
                return config.ensure_dir(Path(override).expanduser(), f"${variable}")
            return config.ensure_dir(default, "the default folder")

        def optional_path(variable: str) -> Path | None:
            value = env.get(variable, "").strip()
            return Path(value) if value else None

        figures_default = (Path(default_figures_dir) if default_figures_dir is not None
                           else config.REPO_ROOT / "figures" / profile)
        return cls(profile=profile,
                   figures_dir=folder(figures_dir, "figures_dir", config.FIGURES_ENV_VAR, figures_default),
                   results_dir=folder(results_dir, "results_dir", config.RESULTS_ENV_VAR, config.REPO_ROOT / "results" / profile),
                   command=command, n_jobs=n_jobs, backend=backend, scheduler_address=scheduler_address,
                   letters_file=optional_path(config.LETTERS_PATH_ENV_VAR), cache_home=optional_path("XDG_CACHE_HOME"),
                   chromium=optional_path(config.CHROMIUM_ENV_VAR))
