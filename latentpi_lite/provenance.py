"""Atomic writes and the provenance record every written file carries beside it.

``figures/table_1a.md`` gets ``figures/table_1a.md.provenance.json`` holding the command, the
profile, the git commit (and whether the tree was dirty), the date, the wall time, the machine and
the versions of the packages that shape the numbers.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
from importlib import metadata
from pathlib import Path
from typing import Any

from latentpi_lite import config


_VERSIONED_PACKAGES = (
    "latentpi_lite", "numpy", "scipy", "torch", "control", "mujoco", "gymnasium",
    "gymnasium-robotics", "matplotlib", "meshcat",
)


_UMASK_LOCK = threading.Lock()


def current_umask() -> int:
    """This process's umask (e.g. ``0o022``), read from ``/proc/self/status`` where Linux has it,
    else by setting and restoring it (under a lock: the umask is process-wide)."""
    try:
        with open("/proc/self/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    with _UMASK_LOCK:
        umask = os.umask(0o077)
        os.umask(umask)
    return umask


def default_file_mode() -> int:
    """The mode ``open()`` gives a new file: ``0o666`` less the umask (``0o644`` under ``022``)."""
    return 0o666 & ~current_umask()


def error_naming(path: Path, error: OSError) -> OSError:
    """``error`` as an exception of the same ``OSError`` subclass and errno whose ``filename`` is
    ``path``, so that its message names the file that could not be written (e.g.
    ``[Errno 28] No space left on device: 'figures/x.json'``); without an errno, a plain ``OSError``
    whose message names it."""
    if error.errno is None:
        return OSError(f"could not write {path}: {error}")
    reason = error.strerror or os.strerror(error.errno)
    try:
        return type(error)(error.errno, reason, str(path))
    except TypeError:                       # a subclass with another constructor
        return OSError(error.errno, reason, str(path))


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``.

    A reader never sees a half-written file; an interrupted write leaves the old file intact.
    The file gets the mode a plain ``open(path, "w")`` would give (:func:`default_file_mode`),
    not ``mkstemp``'s private 0600, so others can read the results the umask lets them read.

    On failure (a full disk, no permission) the temporary file is removed and an ``OSError`` of
    the same subclass and errno is raised with ``filename`` = ``path`` (its message names the
    destination); the original error is its ``__cause__``.
    """
    path = Path(path)
    tmp: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            os.fchmod(handle.fileno(), default_file_mode())
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException as error:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        if isinstance(error, OSError):
            raise error_naming(path, error) from error
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | os.PathLike, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=str) + "\n")


def git_commit() -> dict[str, Any]:
    """``{"commit": sha or None, "dirty": bool or None}`` of the repository holding the package.

    ``dirty`` says whether tracked files other than ``figures/`` differ from the commit: the
    outputs a run rewrites as it goes do not make the code that wrote them dirty."""
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=config.REPO_ROOT, capture_output=True, text=True,
            check=True, timeout=10,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", ".", ":(exclude)figures"],
            cwd=config.REPO_ROOT,
            capture_output=True, text=True, check=True, timeout=10,
        ).stdout
        return {"commit": sha, "dirty": bool(status.strip())}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {}
    for name in _VERSIONED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def machine() -> dict[str, Any]:
    return {
        "hostname": platform.node(),
        "platform": platform.platform(),
        "processor": platform.processor() or platform.machine(),
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
    }


def provenance_record(command: str | None = None, wall_time_s: float | None = None,
                      profile: str | None = None, **extra: Any) -> dict[str, Any]:
    """What a written file carries beside it. ``command`` defaults to this process's argv;
    ``profile``: the run's (:class:`latentpi_lite.context.RunContext`), None when it has none."""
    return {
        "command": command if command is not None else " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "profile": profile,
        "git": git_commit(),
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "wall_time_s": None if wall_time_s is None else round(float(wall_time_s), 3),
        "machine": machine(),
        "versions": package_versions(),
        **extra,
    }


def provenance_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".provenance.json")


def write_provenance(path: str | os.PathLike, command: str | None = None,
                     wall_time_s: float | None = None, profile: str | None = None, **extra: Any) -> Path:
    """Write ``<path>.provenance.json`` beside ``path`` (which must exist)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no file to describe: {path}")
    record = provenance_record(command=command, wall_time_s=wall_time_s, profile=profile, file=path.name, **extra)
    return atomic_write_json(provenance_path(path), record)


def save_figure(fig, name: str, figures_dir: str | os.PathLike, command: str | None = None,
                wall_time_s: float | None = None, dpi: int = 120, profile: str | None = None, **extra: Any) -> Path:
    """Save a matplotlib figure atomically into ``figures_dir`` with provenance
    (:meth:`latentpi_lite.context.RunContext.save_figure` fills in the folder, command and profile).

    ``name`` is a file name such as ``"01_step_responses.png"``; returns the written path.
    """
    import io

    if Path(name).name != name:
        raise ValueError(f"figure name must be a bare file name, got {name!r}")
    path = Path(figures_dir) / name
    buffer = io.BytesIO()
    fig.savefig(buffer, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight",
                metadata={"Software": None} if path.suffix == ".png" else None)
    atomic_write_bytes(path, buffer.getvalue())
    write_provenance(path, command=command, wall_time_s=wall_time_s, profile=profile, **extra)
    return path
