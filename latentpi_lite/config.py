"""The profile switch (quick / full / paper), seeding, and where things are written (the package's foundation).

The profile is read from the environment here (:func:`profile_name`: ``LATENTPI_PROFILE`` if set,
else ``LATENTPI_QUICK``) by the entry points only: ``reproduce`` and each notebook's first cell. They pass the name down as a
value; each experiment turns it into its settings once (``<experiment>_settings(profile)``, the
profile's overrides on the full-profile defaults: :mod:`latentpi_lite.experiments.profiles`).
Quick mode shrinks sizes (episodes, epochs, seeds); it never skips a code path.
"""

from __future__ import annotations

import contextlib
import os
import random
import tempfile
from pathlib import Path

import numpy as np

QUICK_ENV_VAR = "LATENTPI_QUICK"
PROFILE_ENV_VAR = "LATENTPI_PROFILE"
#: quick: CI-sized, every code path; full: the committed results, sized for about an hour on a
#: 2-core machine; paper: the training study's plateau budget (longer; resumable).
PROFILE_NAMES = ("quick", "full", "paper")
FIGURES_ENV_VAR = "LATENTPI_FIGURES_DIR"
RESULTS_ENV_VAR = "LATENTPI_RESULTS_DIR"

REPO_ROOT = Path(__file__).resolve().parents[1]


def is_quick() -> bool:
    """True when the profile (:func:`profile_name`) is quick."""
    return profile_name() == "quick"


def _quick_from_env() -> bool:
    """True unless ``LATENTPI_QUICK`` is ``0``, ``false`` or ``no``: unset (or ``""``) means quick,
    so a long profile is always a deliberate choice."""
    value = os.environ.get(QUICK_ENV_VAR, "").strip().lower()
    if value in ("", "1", "true", "yes"):
        return True
    if value in ("0", "false", "no"):
        return False
    raise ValueError(f"{QUICK_ENV_VAR}={value!r}: use 1 (quick profile) or 0 (full profile)")


def profile_name() -> str:
    """One of :data:`PROFILE_NAMES`: ``$LATENTPI_PROFILE`` if set, else ``"quick"`` or ``"full"``
    from ``$LATENTPI_QUICK`` (unset: quick). Read at call time (not import time) so ``reproduce
    --profile`` and notebooks can switch it."""
    named = os.environ.get(PROFILE_ENV_VAR, "").strip().lower()
    if named:
        if named not in PROFILE_NAMES:
            raise ValueError(f"{PROFILE_ENV_VAR}={named!r}: use one of {', '.join(PROFILE_NAMES)}")
        return named
    return "quick" if _quick_from_env() else "full"


def set_profile(name: str) -> None:
    """Switch the profile for this process and the processes it starts (e.g. joblib workers):
    ``$LATENTPI_QUICK`` says quick or not; ``$LATENTPI_PROFILE`` is set for "paper" only (and
    removed otherwise, so the two never disagree)."""
    if name not in PROFILE_NAMES:
        raise ValueError(f"profile {name!r}: expected one of {', '.join(PROFILE_NAMES)}")
    os.environ[QUICK_ENV_VAR] = "1" if name == "quick" else "0"
    if name == "paper":
        os.environ[PROFILE_ENV_VAR] = name
    else:
        os.environ.pop(PROFILE_ENV_VAR, None)


@contextlib.contextmanager
def profile_scope(name: str):
    """Run a block under profile ``name`` (:func:`set_profile`), then restore the environment as it was."""
    saved = {var: os.environ.get(var) for var in (QUICK_ENV_VAR, PROFILE_ENV_VAR)}
    try:
        set_profile(name)
        yield
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def set_seed(seed: int) -> None:
    """Seed ``random``, numpy's global generator and torch (CPU and CUDA)."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    random.seed(int(seed))
    np.random.seed(int(seed) % 2**32)
    import torch  # local: keep `import latentpi_lite.config` light for the control notebook

    torch.manual_seed(int(seed))


@contextlib.contextmanager
def torch_threads(n: int):
    """Run a block with ``n`` torch intra-op CPU threads, then restore the count it had."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"torch thread count must be an int >= 1, got {n!r}")
    import torch  # local, as in set_seed

    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


COMMITTED_FIGURES_DIR = REPO_ROOT / "figures"
"""The committed full-profile results: only ``reproduce --profile full`` writes here (it sets
``$LATENTPI_FIGURES_DIR`` to this folder for itself and its workers); ``reproduce --profile
paper`` writes its committed results to ``figures/paper/``."""


def _dir_from_env(name: str, default: Path) -> Path:
    """``$name`` as a folder (created), else ``default``; a set but empty or non-folder value is an error."""
    override = os.environ.get(name)
    if override is not None and not override.strip():
        raise ValueError(f"${name} is set but empty: unset it or give a folder")
    path = Path(override).expanduser() if override is not None else default
    return ensure_dir(path, f"${name}" if override is not None else "the default folder")


def ensure_dir(path: str | os.PathLike, what: str) -> Path:
    """``path`` as an existing folder (created with its parents); a ``ValueError`` naming ``what``
    and the path if it is empty, a file, or cannot be created."""
    if not str(path).strip():
        raise ValueError(f"{what}: an empty path is not a folder")
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {str(path)!r} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"{what} {str(path)!r} cannot be created: {error.strerror or error}") from error
    return path


def check_writable(path: str | os.PathLike, what: str) -> Path:
    """:func:`ensure_dir`, then create and delete a probe file in it: a ``ValueError`` naming
    ``what`` and the path if it cannot be written (read-only, no permission). Run before any work."""
    path = ensure_dir(path, what)
    try:
        with tempfile.NamedTemporaryFile(dir=path, prefix=".latentpi_write_probe_"):
            pass
    except OSError as error:
        raise ValueError(f"{what} {str(path)!r} is not writable: {error.strerror or error}") from error
    return path


def figures_dir() -> Path:
    """Where figures and tables go (created).

    ``$LATENTPI_FIGURES_DIR`` if set; otherwise ``figures/<profile>/`` (``figures/quick/`` and
    ``figures/full/`` are git-ignored), so that notebooks and library calls
    never overwrite the committed results in ``figures/``, which only ``reproduce --profile full``
    writes (:data:`COMMITTED_FIGURES_DIR`).
    """
    return _dir_from_env(FIGURES_ENV_VAR, REPO_ROOT / "figures" / profile_name())


def results_dir() -> Path:
    """The results cache (one JSON per job, created): ``$LATENTPI_RESULTS_DIR`` or ``results/<profile>/``."""
    return _dir_from_env(RESULTS_ENV_VAR, REPO_ROOT / "results" / profile_name())
