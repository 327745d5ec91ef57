"""Per-job claims, so that several runs (or a cluster's workers) on one results folder split the jobs.

Before computing a job, a worker takes a *claim* on it, ``<key>.claim`` beside the record,
holding the owner's pid, host and start time and refreshed while the job runs. The claim is
written whole to a temporary file in the same folder, fsynced, then hard-linked into place
(``os.link`` fails if the name is taken), so a claim never appears empty or half-written and a
failed write (a full disk) leaves nothing behind. A run that finds a job claimed waits for its
record. A claim is stale, and broken, when its owner died (its pid is gone on this host), when
it was not refreshed for :data:`CLAIM_TIMEOUT_S`, or when it is empty or unreadable and older
than :data:`EMPTY_CLAIM_GRACE_S`. An interrupted run removes the claims that it and its local
workers hold (:func:`release_claims`); loky workers also exit on their own when the process
that started them dies (:func:`exit_with_parent`).
"""

from __future__ import annotations

import contextlib
import errno
import json
import logging
import os
import re
import socket
import tempfile
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Collection, Iterable, Iterator

from latentpi_lite import validate
from latentpi_lite.runner.jobs import utc_now
from latentpi_lite.provenance import error_naming, default_file_mode

logger = logging.getLogger("latentpi_lite.runner.sweep")

CLAIM_TIMEOUT_S = 600.0
"""A claim not refreshed for this long (seconds) is stale: its owner stopped without removing it."""

EMPTY_CLAIM_GRACE_S = 5.0
"""An empty or unreadable claim older than this (seconds) is stale. Claims appear complete (hard
link), so such a file is debris of a crash or of a writer without hard links caught mid-write;
the grace covers that writer's gap between creating the file and filling it."""

_NO_HARD_LINKS = {errno.EPERM, errno.EOPNOTSUPP, errno.ENOTSUP, errno.ENOSYS, errno.EMLINK}
"""``os.link`` errnos meaning the file system refuses hard links (then the claim is created in place)."""

_CLAIM_TEMP = re.compile(r"^\.(?P<claim>.+\.claim)\.(?P<pid>\d+)\.[^.]+\.tmp$")
"""A claim's temporary file, ``.<key>.claim.<writer pid>.<random>.tmp``, beside the claim."""

# --------------------------------------------------------------------------- claims


def claim_path(record_path: Path) -> Path:
    """``<key>.claim`` beside ``<key>.json``: who is computing that job now."""
    return record_path.with_suffix(".claim")


def pid_alive(pid: int) -> bool:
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


def _is_complete(owner: dict) -> bool:
    """Whether a claim's contents name an owner: an int ``pid`` and a non-empty ``host``."""
    return validate.is_int(owner.get("pid")) and isinstance(owner.get("host"), str) and bool(owner["host"])


def describe_owner(owner: dict | None) -> str:
    """``pid 123 on host since <utc>`` for a claim's owner, or what stands in for one."""
    if owner is None:
        return "nobody (the claim is gone)"
    if not _is_complete(owner):
        return "an unknown owner (the claim is empty or unreadable)"
    return f"pid {owner['pid']} on {owner['host']} since {owner.get('started_utc', '?')}"


def read_claim(path: Path) -> dict | None:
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
    """Why the claim at ``path`` held by ``owner`` is stale, or ``None`` while it is live.

    Stale: gone, not refreshed for ``timeout_s``, empty or unreadable (``owner`` names no pid and
    host) and older than :data:`EMPTY_CLAIM_GRACE_S`, or held by a pid not running on this host.
    """
    try:
        age_s = time.time() - path.stat().st_mtime
    except FileNotFoundError:
        return "it is gone"
    if age_s > timeout_s:
        return f"not refreshed for {age_s:.0f} s (timeout {timeout_s:.0f} s)"
    if not _is_complete(owner):
        if age_s > EMPTY_CLAIM_GRACE_S:
            return f"it is empty or unreadable and {age_s:.0f} s old (grace {EMPTY_CLAIM_GRACE_S:.0f} s)"
        return None
    pid, host = owner.get("pid"), owner.get("host")
    if host == socket.gethostname() and validate.is_int(pid) and not pid_alive(int(pid)):
        return f"its owner, pid {pid} on {host}, is not running"
    return None


def _write_all(fd: int, data: bytes) -> None:
    """``os.write`` until all of ``data`` is written, then fsync."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]
    os.fsync(fd)


def _create_in_place(path: Path, data: bytes) -> bool:
    """Without hard links: create ``path`` exclusively and fill it (False if it exists). On a
    failed write the file is removed; a crash mid-write leaves an empty claim (stale after
    :data:`EMPTY_CLAIM_GRACE_S`)."""
    try:
        fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, default_file_mode())
    except FileExistsError:
        return False
    try:
        _write_all(fd, data)
    except BaseException:
        os.close(fd)
        path.unlink(missing_ok=True)
        raise
    os.close(fd)
    return True


def _write_claim(path: Path) -> dict | None:
    """Put a complete claim of this process at ``path`` if the name is free: its owner dict, or
    ``None`` if a claim is there. On a failed write nothing is left; the ``OSError`` names ``path``."""
    owner = {"pid": os.getpid(), "host": socket.gethostname(), "started_utc": utc_now()}
    data = json.dumps(owner).encode("utf-8")
    tmp: str | None = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp")
        try:
            os.fchmod(fd, default_file_mode())
            _write_all(fd, data)
        finally:
            os.close(fd)
        try:
            os.link(tmp, path)
        except FileExistsError:
            return None
        except OSError as error:
            if error.errno not in _NO_HARD_LINKS:
                raise
            return owner if _create_in_place(path, data) else None
        return owner
    except OSError as error:
        raise error_naming(path, error) from error
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)


def try_claim(path: Path, timeout_s: float) -> dict | None:
    """Take the claim (its owner dict), or find a live one (``None``); a stale one is broken."""
    for _ in range(3):
        owner = _write_claim(path)
        if owner is not None:
            return owner
        held_by = read_claim(path)
        if held_by is None:
            continue                                       # released meanwhile: try again
        reason = claim_stale_reason(path, held_by, timeout_s)
        if reason is None:
            return None
        if read_claim(path) == held_by:                   # not re-claimed since it was read
            logger.warning("breaking the stale claim %s held by %s: %s", path, describe_owner(held_by), reason)
            path.unlink(missing_ok=True)
    return None


def release_claim(path: Path, owner: dict) -> bool:
    """Remove the claim at ``path`` if ``owner`` still holds it (True if removed)."""
    if read_claim(path) != owner:
        return False
    path.unlink(missing_ok=True)
    return True


def release_claims(paths: Iterable[Path], owner_pids: Collection[int]) -> list[Path]:
    """Remove the claims among ``paths`` held on this host by one of ``owner_pids`` or by a
    process that is no longer running, and the temporary claim files beside them of
    ``owner_pids`` (or, older than :data:`EMPTY_CLAIM_GRACE_S`, of pids not running here: the
    name does not say the host); returns the claims removed.

    For a run that is stopping, once its local workers are stopped: its own claims and its
    workers' (dead by then; joblib may have killed them before their pids could be asked for),
    which would otherwise stay until a later run breaks them. Live processes' claims stay.
    """
    host, pids = socket.gethostname(), {int(pid) for pid in owner_pids}

    def ours(pid: int) -> bool:
        return pid in pids or not pid_alive(pid)

    removed, names_by_folder = [], {}
    for path in paths:
        names_by_folder.setdefault(path.parent, set()).add(path.name)
        owner = read_claim(path)
        if owner and _is_complete(owner) and owner["host"] == host and ours(int(owner["pid"])) \
                and release_claim(path, owner):
            removed.append(path)
    for folder, names in names_by_folder.items():
        try:
            entries = os.listdir(folder)
        except OSError:
            continue
        for entry in entries:
            match = _CLAIM_TEMP.match(entry)
            if not (match and match["claim"] in names):
                continue
            with contextlib.suppress(OSError):
                pid = int(match["pid"])
                if pid in pids or (not pid_alive(pid)
                                   and time.time() - (folder / entry).stat().st_mtime > EMPTY_CLAIM_GRACE_S):
                    os.unlink(folder / entry)
    if removed:
        logger.warning("removed %d claim(s) of this interrupted run or its workers: %s", len(removed),
                       ", ".join(path.name for path in removed))
    return removed


@contextmanager
def claim_heartbeat(path: Path, timeout_s: float, owner: dict | None = None) -> Iterator[None]:
    """Refresh the claim's mtime every ``timeout_s / 5`` while the job runs, then remove the claim
    (only if ``owner`` still holds it, when given: another run may have taken it since)."""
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
        if owner is None:
            path.unlink(missing_ok=True)
        else:
            release_claim(path, owner)


_PARENT_WATCH: dict[str, int] = {}


def exit_with_parent(parent_pid: int) -> None:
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


