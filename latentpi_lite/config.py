"""The quick/full profile switch, seeding, and where things are written.

Quick mode is one environment variable, ``LATENTPI_QUICK``, read only here (:func:`is_quick`).
Quick mode shrinks sizes (episodes, epochs, seeds); it never skips a code path. Everything that
depends on the profile asks :func:`pick` for its size::

    n_epochs = pick(quick=3, full=300)
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import TypeVar

import numpy as np

QUICK_ENV_VAR = "LATENTPI_QUICK"
FIGURES_ENV_VAR = "LATENTPI_FIGURES_DIR"
RESULTS_ENV_VAR = "LATENTPI_RESULTS_DIR"

REPO_ROOT = Path(__file__).resolve().parent.parent

T = TypeVar("T")


def is_quick() -> bool:
    """True when ``LATENTPI_QUICK`` is set to anything but ``""``, ``0``, ``false`` or ``no``.

    Read at call time (not import time) so ``reproduce --profile`` and notebooks can switch it.
    """
    value = os.environ.get(QUICK_ENV_VAR, "").strip().lower()
    if value in ("", "0", "false", "no"):
        return False
    if value in ("1", "true", "yes"):
        return True
    raise ValueError(f"{QUICK_ENV_VAR}={value!r}: use 1 (quick profile) or 0 (full profile)")


def profile_name() -> str:
    """``"quick"`` or ``"full"``."""
    return "quick" if is_quick() else "full"


def set_profile(name: str) -> None:
    """Switch the profile for this process and the processes it starts (e.g. joblib workers)."""
    if name not in ("quick", "full"):
        raise ValueError(f"profile {name!r}: expected 'quick' or 'full'")
    os.environ[QUICK_ENV_VAR] = "1" if name == "quick" else "0"


def pick(quick: T, full: T) -> T:
    """The value for the active profile."""
    return quick if is_quick() else full


def set_seed(seed: int) -> None:
    """Seed ``random``, numpy's global generator and torch (CPU and CUDA)."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    random.seed(int(seed))
    np.random.seed(int(seed) % 2**32)
    import torch  # local: keep `import latentpi_lite.config` light for the control notebook

    torch.manual_seed(int(seed))


def figures_dir() -> Path:
    """Where figures and tables go.

    ``$LATENTPI_FIGURES_DIR`` if set; otherwise ``figures/`` for the full profile and
    ``figures/quick/`` (git-ignored) for the quick one, so a quick run never overwrites the
    committed full-profile results.
    """
    override = os.environ.get(FIGURES_ENV_VAR)
    path = Path(override) if override else REPO_ROOT / "figures" / ("quick" if is_quick() else "")
    path.mkdir(parents=True, exist_ok=True)
    return path


def results_dir() -> Path:
    """The results cache (one JSON per job): ``$LATENTPI_RESULTS_DIR`` or ``results/<profile>/``."""
    override = os.environ.get(RESULTS_ENV_VAR)
    path = Path(override) if override else REPO_ROOT / "results" / profile_name()
    path.mkdir(parents=True, exist_ok=True)
    return path
