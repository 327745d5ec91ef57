"""Per-job claims, so that several runs (or a cluster's workers) on one results folder split the jobs.

Before computing a job, a worker takes a *claim* on it, ``<key>.claim`` beside the record
(created exclusively, holding the owner's pid and host, refreshed while the job runs). A run that
finds a job claimed waits for its record. A claim whose owner died (its pid is gone on this host)
or that was not refreshed for :data:`CLAIM_TIMEOUT_S` is stale and broken. Loky workers also
exit on their own when the process that started them dies (:func:`_exit_with_parent`).
"""

from __future__ import annotations

import json
import logging
import os
import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator



from latentpi_lite.pipeline.jobs import _is_int, utc_now

logger = logging.getLogger("latentpi_lite.pipeline.sweep")

CLAIM_TIMEOUT_S = 600.0
"""A claim not refreshed for this long (seconds) is stale: its owner stopped without removing it."""

# --------------------------------------------------------------------------- claims


def claim_path(record_path: Path) -> Path:
    """``<key>.claim`` beside ``<key>.json``: who is computing that job now."""
    return record_path.with_suffix(".claim")


def _pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this host (a zombie counts as dead)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:          # another user's live process
        return True
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _read_claim(path: Path) -> dict | None:
    """The claim's owner ``{"pid", "host", "started_utc"}``; ``{}`` if being written or unreadable,
    ``None`` if there is no claim."""
    try:
        owner = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return owner if isinstance(owner, dict) else {}


def claim_stale_reason(path: Path, owner: dict, timeout_s: float = CLAIM_TIMEOUT_S) -> str | None:
    """Why the claim at ``path`` held by ``owner`` is stale, or ``None`` while it is live."""
    try:
        age_s = time.time() - path.stat().st_mtime
    except FileNotFoundError:
        return "it is gone"
    if age_s > timeout_s:
        return f"not refreshed for {age_s:.0f} s (timeout {timeout_s:.0f} s)"
    pid, host = owner.get("pid"), owner.get("host")
    if host == socket.gethostname() and _is_int(pid) and not _pid_alive(int(pid)):
        return f"its owner, pid {pid} on {host}, is not running"
    return None


def _try_claim(path: Path, timeout_s: float) -> bool:
    """Create the claim exclusively (True), or find a live one (False); a stale one is broken."""
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o666)
        except FileExistsError:
            owner = _read_claim(path)
            if owner is None:
                continue                                   # released meanwhile: try again
            reason = claim_stale_reason(path, owner, timeout_s)
            if reason is None:
                return False
            if _read_claim(path) == owner:                 # not re-claimed since it was read
                logger.warning("breaking the stale claim %s held by %s: %s", path, owner, reason)
                path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump({"pid": os.getpid(), "host": socket.gethostname(), "started_utc": utc_now()}, handle)
        return True
    return False


@contextmanager
def _claim_heartbeat(path: Path, timeout_s: float) -> Iterator[None]:
    """Refresh the claim's mtime every ``timeout_s / 5`` while the job runs, then remove the claim."""
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(timeout_s / 5):
            try:
                os.utime(path)
            except OSError:
                return

    thread = threading.Thread(target=beat, name=f"claim {path.name}", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        path.unlink(missing_ok=True)


_PARENT_WATCH: dict[str, int] = {}


def _exit_with_parent(parent_pid: int) -> None:
    """In a worker started by the sweep's process: exit as soon as that process is gone.

    A loky worker otherwise outlives a parent killed by SIGKILL for minutes (loky's idle timeout).
    Started once per worker; does nothing in the parent itself or in workers it did not start.
    """
    if os.getpid() == parent_pid or os.getppid() != parent_pid or _PARENT_WATCH.get("pid") == parent_pid:
        return
    _PARENT_WATCH["pid"] = parent_pid

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, name="exit with the sweep's process", daemon=True).start()


