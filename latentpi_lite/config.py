"""The profile names, seeding, thread scoping and folder checks (the package's foundation): pure helpers.

The profile and the folders of a run are resolved once, by the entry points (``reproduce`` and
each notebook's first cell), into a :class:`latentpi_lite.context.RunContext`, the one reader of
the environment variables named here. They pass the profile down as a value; each experiment turns it into its settings once (``<experiment>_settings(profile)``, the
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

from latentpi_lite import validate

QUICK_ENV_VAR = "LATENTPI_QUICK"
PROFILE_ENV_VAR = "LATENTPI_PROFILE"
#: quick: CI-sized, every code path; full: the committed results, sized for about an hour on a
#: 2-core machine; paper: the training study's plateau budget (longer; resumable).
PROFILE_NAMES = ("quick", "full", "paper")
FIGURES_ENV_VAR = "LATENTPI_FIGURES_DIR"
RESULTS_ENV_VAR = "LATENTPI_RESULTS_DIR"
#: Where this machine keeps what the tasks read (read by the run context, passed down as paths).
LETTERS_PATH_ENV_VAR = "LATENTPI_LETTERS_PATH"
CHROMIUM_ENV_VAR = "LATENTPI_CHROMIUM"

REPO_ROOT = Path(__file__).resolve().parents[1]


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
    validate.check_count(n, "torch thread count", 1)
    import torch  # local, as in set_seed

    before = torch.get_num_threads()
    torch.set_num_threads(int(n))
    try:
        yield
    finally:
        torch.set_num_threads(before)


COMMITTED_FIGURES_DIR = REPO_ROOT / "figures"
"""The committed full-profile results: only ``reproduce --profile full`` writes here (its run
context's ``figures_dir``); ``reproduce --profile
paper`` writes its committed results to ``figures/paper/``."""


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
