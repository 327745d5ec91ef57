"""The run context: the profile, the output and cache folders, and how sweeps run, as one value.

An entry point builds it once — ``reproduce`` (:func:`latentpi_lite.pipeline.reproduce.main`) or
a notebook's first cell, both with :meth:`RunContext.from_environment` — and passes it down to
every stage (``stage(ctx)``). :meth:`RunContext.from_environment` is the package's one reader of
the run-state environment variables (``LATENTPI_PROFILE``, ``LATENTPI_QUICK``,
``LATENTPI_FIGURES_DIR``, ``LATENTPI_RESULTS_DIR``); an explicit argument wins over its variable.
See ``docs/decisions.md``, "Run context (issue 23)".
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
from pathlib import Path
from typing import Mapping

from latentpi_lite import config


@dataclasses.dataclass(frozen=True)
class RunContext:
    """What a run is: ``profile`` (one of :data:`config.PROFILE_NAMES`), where figures and tables go
    (``figures_dir``) and where job records are cached (``results_dir``), the command line that
    started it (for provenance), and how sweeps run (``n_jobs``, ``backend``, ``scheduler_address``:
    :func:`latentpi_lite.runner.sweep.run_jobs`'s arguments)."""

    profile: str
    figures_dir: Path
    results_dir: Path
    command: str | None = None
    n_jobs: int = 1
    backend: str = "loky"
    scheduler_address: str | None = None

    def __post_init__(self) -> None:
        if self.profile not in config.PROFILE_NAMES:
            raise ValueError(f"profile {self.profile!r}: expected one of {', '.join(config.PROFILE_NAMES)}")
        if isinstance(self.n_jobs, bool) or not isinstance(self.n_jobs, int) or self.n_jobs == 0:
            raise ValueError(f"n_jobs must be a non-zero int (-1 = all cores), got {self.n_jobs!r}")
        if not isinstance(self.backend, str) or not self.backend:
            raise ValueError(f"backend must be a joblib backend name, got {self.backend!r}")
        object.__setattr__(self, "figures_dir", Path(self.figures_dir))
        object.__setattr__(self, "results_dir", Path(self.results_dir))

    @property
    def is_quick(self) -> bool:
        return self.profile == "quick"

    def replace(self, **changes) -> "RunContext":
        """A copy with ``changes`` (``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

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
        ``results/<profile>/``. Both folders are created. ``environ`` (default ``os.environ``) is
        read here and nowhere else in the package.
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

        figures_default = (Path(default_figures_dir) if default_figures_dir is not None
                           else config.REPO_ROOT / "figures" / profile)
        return cls(profile=profile,
                   figures_dir=folder(figures_dir, "figures_dir", config.FIGURES_ENV_VAR, figures_default),
                   results_dir=folder(results_dir, "results_dir", config.RESULTS_ENV_VAR, config.REPO_ROOT / "results" / profile),
                   command=command, n_jobs=n_jobs, backend=backend, scheduler_address=scheduler_address)


# ---------------------------------------------------------------- transition: the ambient context
#
# The call sites that are not handed a context yet (the stages take a profile; their writers and
# the sweep's job functions find their folders here) read the context of this process through
# these, each from :meth:`RunContext.from_environment`. ``reproduce`` exports the context it built
# (:func:`export_environment`), so that they and the workers it starts see that context. To be
# replaced by a context passed down (``docs/decisions.md``, "Run context (issue 23)").


def ambient() -> RunContext:
    """This process's context as its environment says (:meth:`RunContext.from_environment`)."""
    return RunContext.from_environment()


def profile_name() -> str:
    """The profile of :func:`ambient`."""
    return ambient().profile


def is_quick() -> bool:
    """True when the profile of :func:`ambient` is quick."""
    return profile_name() == "quick"


def figures_dir() -> Path:
    """Where figures and tables go (:func:`ambient`: ``$LATENTPI_FIGURES_DIR`` or ``figures/<profile>/``, created)."""
    return ambient().figures_dir


def results_dir() -> Path:
    """The results cache (:func:`ambient`: ``$LATENTPI_RESULTS_DIR`` or ``results/<profile>/``, created)."""
    return ambient().results_dir


_EXPORTED = (config.QUICK_ENV_VAR, config.PROFILE_ENV_VAR, config.FIGURES_ENV_VAR, config.RESULTS_ENV_VAR)


def export_environment(ctx: RunContext | None = None, *, profile: str | None = None,
                       folders: bool = True) -> None:
    """Write ``ctx``'s profile (and, with ``folders``, its folders) to ``os.environ``, for the
    call sites above and the worker processes started after it. ``profile`` alone: switch the
    profile only (``$LATENTPI_QUICK``; ``$LATENTPI_PROFILE`` for "paper" only)."""
    name = ctx.profile if ctx is not None else profile
    if name not in config.PROFILE_NAMES:
        raise ValueError(f"profile {name!r}: expected one of {', '.join(config.PROFILE_NAMES)}")
    os.environ[config.QUICK_ENV_VAR] = "1" if name == "quick" else "0"
    if name == "paper":
        os.environ[config.PROFILE_ENV_VAR] = name
    else:
        os.environ.pop(config.PROFILE_ENV_VAR, None)
    if ctx is not None and folders:
        os.environ[config.FIGURES_ENV_VAR] = str(ctx.figures_dir.resolve())
        os.environ[config.RESULTS_ENV_VAR] = str(ctx.results_dir.resolve())


def set_profile(name: str) -> None:
    """Switch the profile of :func:`ambient` for this process and the processes it starts."""
    export_environment(profile=name)


@contextlib.contextmanager
def profile_scope(name: str):
    """Run a block under profile ``name`` (:func:`set_profile`), then restore the environment as it was."""
    saved = {var: os.environ.get(var) for var in _EXPORTED[:2]}
    try:
        set_profile(name)
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
