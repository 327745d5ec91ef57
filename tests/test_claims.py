"""Claims that share the work and cannot stall a run: two runs on one results folder split the
jobs; claims are never empty or half-written, empty ones and those of a dead owner or past the
timeout are broken, live ones waited for; the claims of an interrupted run are removed by that run,
and every wait on another run's claim is logged.

That no worker is left after a signal is `tests/test_interrupts.py`'s; it is not repeated here.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import signal
import socket
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import psutil
import pytest

from latentpi_lite import provenance
from latentpi_lite.runner import claims, sweep
from latentpi_lite.runner.claims import claim_path, claim_stale_reason
from latentpi_lite.runner.jobs import Job, job_key, result_path

from sweep_stand_ins import CHILD_SWEEP, echo_job  # noqa: E402  (tests/ is on sys.path under pytest)


def toy_jobs(experiment: str, n: int) -> list[Job]:
    return [Job(experiment, "toy", "m", None, 1.0, seed, "quick") for seed in range(n)]


def folder_entries(folder: Path) -> list[str]:
    """Every name in ``folder``, hidden temporary files included ([] if it does not exist)."""
    return sorted(os.listdir(folder)) if folder.is_dir() else []


def wait_until(condition, timeout_s: float, what: str) -> None:
    """Poll ``condition()`` every 0.05 s until it holds; fail naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out after {timeout_s:.0f} s waiting for {what}"
        time.sleep(0.05)


def in_thread(call, what: str, hang_s: float = 600):
    """``call()``'s value, run in a daemon thread so that a regression that waits on a claim for
    the claim timeout fails after ``hang_s`` instead of hanging the suite."""
    outcome: dict = {}

    def target() -> None:
        try:
            outcome["value"] = call()
        except BaseException as error:  # noqa: BLE001 -- re-raised in the test's thread
            outcome["error"] = error

    thread = threading.Thread(target=target, daemon=True)
    thread.start()
    thread.join(hang_s)
    assert not thread.is_alive(), f"{what} still waits after {hang_s:.0f} s"
    if "error" in outcome:
        raise outcome["error"]
    return outcome["value"]


# ------------------------------------------------------------------ written whole, or not at all

@pytest.mark.parametrize("hard_links", [True, False], ids=["hard-link", "no-hard-links"])
def test_a_claim_appears_complete_and_leaves_no_temporary_file(tmp_path, monkeypatch, hard_links):
    """The claim holds this process's pid, host and start time, has the umask's mode, no temp
    file stays beside it, and a second claim on it is refused; without hard links too."""
    if not hard_links:
        def refuse(*args, **kwargs):
            raise OSError(errno.EPERM, os.strerror(errno.EPERM))
        monkeypatch.setattr(os, "link", refuse)
    path = tmp_path / "abc.claim"
    owner = claims.try_claim(path, timeout_s=3600)
    assert owner is not None
    assert json.loads(path.read_text()) == owner
    assert (owner["pid"], owner["host"]) == (os.getpid(), socket.gethostname()) and owner["started_utc"]
    assert path.stat().st_mode & 0o777 == provenance.default_file_mode()
    assert folder_entries(tmp_path) == ["abc.claim"]
    assert claims.try_claim(path, timeout_s=3600) is None          # live (this process): not taken twice
    assert folder_entries(tmp_path) == ["abc.claim"]


@pytest.mark.parametrize("failing, hard_links", [("write", True), ("fsync", True), ("write", False)],
                         ids=["write", "fsync", "write-without-hard-links"])
def test_a_failed_claim_write_leaves_no_claim_and_no_temporary_file(tmp_path, monkeypatch, failing, hard_links):
    """A full disk while the claim is written (os.write or os.fsync raising ENOSPC for files in
    the results folder; without hard links, for the claim written in place) fails the job with
    the claim named, and leaves nothing in the folder."""
    results = tmp_path / "results"
    real = getattr(os, failing)

    def full_disk(fd, *args):
        written = os.readlink(f"/proc/self/fd/{fd}")
        if written.startswith(str(results.resolve())) and (hard_links or written.endswith(".claim")):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(fd, *args)

    monkeypatch.setattr(os, failing, full_disk)
    if not hard_links:
        def refuse(*args, **kwargs):
            raise OSError(errno.EPERM, os.strerror(errno.EPERM))
        monkeypatch.setattr(os, "link", refuse)
    job = toy_jobs("full_disk", 1)[0]
    with pytest.raises(sweep.JobFailedError, match=r"No space left on device.*\.claim"):
        sweep.run_jobs([job], echo_job, results_dir=results, progress=False)
    assert folder_entries(results / "full_disk") == []


# ------------------------------------------------------------------ empty claims do not stall a run

@pytest.mark.parametrize("content", [b"", b'{"pid": 12', b"[]"], ids=["empty", "truncated", "no-owner"])
def test_an_old_empty_or_unreadable_claim_is_broken_at_once(tmp_path, caplog, content):
    """A claim with no owner in it, older than EMPTY_CLAIM_GRACE_S, is broken by the next run
    even with an hour's claim timeout: the job is computed and the break is logged."""
    results = tmp_path / "results"
    job = toy_jobs("empty_claim", 1)[0]
    claim = claim_path(result_path(job, results))
    claim.parent.mkdir(parents=True)
    claim.write_bytes(content)
    old = time.time() - claims.EMPTY_CLAIM_GRACE_S - 30
    os.utime(claim, (old, old))
    with caplog.at_level(logging.WARNING, logger=sweep.__name__):
        records = in_thread(lambda: sweep.run_jobs([job], echo_job, results_dir=results, progress=False,
                                                   claim_timeout_s=3600), "the run")
    assert (records.n_computed, records.n_by_other_runs) == (1, 0)
    assert records[0]["result"] == {"seed": 0}
    assert "breaking the stale claim" in caplog.text and "empty or unreadable" in caplog.text
    assert folder_entries(claim.parent) == [result_path(job, results).name]


def test_an_empty_claim_is_live_only_during_its_grace(tmp_path):
    """A fresh empty claim may be one being written in place (no hard links): live; the same
    claim older than the grace is stale, saying why. A complete live claim stays live."""
    claim = tmp_path / "abc.claim"
    claim.write_bytes(b"")
    fresh = time.time() + 60                      # young however long this process waits for a core
    os.utime(claim, (fresh, fresh))
    assert claim_stale_reason(claim, {}, timeout_s=3600) is None
    old = time.time() - claims.EMPTY_CLAIM_GRACE_S - 1
    os.utime(claim, (old, old))
    assert "empty or unreadable" in claim_stale_reason(claim, {}, timeout_s=3600)
    live = {"pid": os.getpid(), "host": socket.gethostname(), "started_utc": "2026-01-01T00:00:00Z"}
    claim.write_text(json.dumps(live))
    os.utime(claim, (old, old))
    assert claim_stale_reason(claim, live, timeout_s=3600) is None


# ------------------------------------------------------------------ waits say who they wait for

def test_a_wait_on_another_process_claim_warns_naming_the_job_and_its_owner(tmp_path, caplog, monkeypatch):
    """Claims held by a live process of this host are waited for with one WARNING per claim
    naming the key and the owner (pid, host), repeated every CLAIM_WAIT_LOG_S while the wait
    lasts; once the owner is killed the jobs are computed here."""
    monkeypatch.setattr(sweep, "CLAIM_WAIT_LOG_S", 0.5)
    results = tmp_path / "results"
    jobs = toy_jobs("waited", 2)
    keys = [job_key(job) for job in jobs]
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(600)"])
    owner_text = f"pid {holder.pid} on {socket.gethostname()}"
    try:
        for job in jobs:
            claim = claim_path(result_path(job, results))
            claim.parent.mkdir(parents=True, exist_ok=True)
            claim.write_text(json.dumps({"pid": holder.pid, "host": socket.gethostname(),
                                         "started_utc": "2026-01-01T00:00:00Z"}))

        def warnings_about(key: str, start: str) -> list[str]:
            return [record.getMessage() for record in list(caplog.records)
                    if record.levelno == logging.WARNING and record.getMessage().startswith(start)
                    and key in record.getMessage()]

        def release_when_warned_twice() -> None:
            try:
                wait_until(lambda: all(warnings_about(key, "still waiting") for key in keys), 120,
                           "a repeated warning for each claim")
            finally:
                holder.kill()                          # the claims turn stale: the jobs run here

        with caplog.at_level(logging.WARNING, logger=sweep.__name__):
            releaser = threading.Thread(target=release_when_warned_twice)
            releaser.start()
            records = sweep.run_jobs(jobs, echo_job, results_dir=results, progress=False, claim_timeout_s=3600)
            releaser.join()
    finally:
        holder.kill()
        holder.wait(timeout=60)
    assert records.n_computed == 2
    for key in keys:
        first, again = warnings_about(key, "waiting for job"), warnings_about(key, "still waiting")
        assert len(first) == 1 and owner_text in first[0], caplog.text
        assert again and all(owner_text in message for message in again), caplog.text


# ------------------------------------------------------------------ interrupted runs remove their claims

CLAIMING_SWEEP_ARGS = ["--experiment", "interrupted", "--count", "4", "--sleep-s", "300", "--started", "seed"]
"""``CHILD_SWEEP``'s arguments (all but ``--n-jobs``) for a sweep of four 300 s jobs, each touching
``started-<its seed>``."""


@pytest.mark.parametrize("signum, n_jobs", [(signal.SIGINT, 2), (signal.SIGTERM, 2), (signal.SIGINT, 1)],
                         ids=["SIGINT-loky", "SIGTERM-loky", "SIGINT-in-process"])
def test_a_signal_to_a_run_leaves_none_of_its_claims(tmp_path, signum, n_jobs):
    """SIGINT or SIGTERM to a run whose jobs hold claims (in loky workers or in the run's own
    process) removes those claims and their temp files before it exits, and leaves no process."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    run = subprocess.Popen([sys.executable, "-c", CHILD_SWEEP, str(tmp_path), *CLAIMING_SWEEP_ARGS,
                            "--n-jobs", str(n_jobs)], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    folder = tmp_path / "results" / "interrupted"
    descendants: list[psutil.Process] = []
    try:
        def running() -> bool:
            assert run.poll() is None, run.stderr.read().decode()[-3000:]
            return len(list(tmp_path.glob("started-*"))) == n_jobs

        wait_until(running, 180, f"{n_jobs} job(s) to start")
        assert len(list(folder.glob("*.claim"))) == n_jobs                  # held while the jobs run
        descendants = psutil.Process(run.pid).children(recursive=True)
        run.send_signal(signum)
        run.wait(timeout=120)
        stderr = run.stderr.read().decode()
        assert run.returncode != 0, stderr[-3000:]
        assert "KeyboardInterrupt" in stderr or signum == signal.SIGTERM, stderr[-3000:]
        assert not [name for name in folder_entries(folder) if name.endswith((".claim", ".tmp"))], \
            (folder_entries(folder), stderr[-3000:])
        _, alive = psutil.wait_procs(descendants, timeout=30)
        assert not alive, f"still running after {signal.Signals(signum).name}: {alive}"
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
            run.wait(timeout=60)
        for process in descendants:
            if process.is_running():
                process.kill()


# ------------------------------------------------------------------ concurrent runs share the jobs

SHARED_SWEEP_ARGS = ["--experiment", "shared", "--n-jobs", "1", "--count", "6", "--sleep-s", "0.4", "--log-calls"]
"""``CHILD_SWEEP``'s arguments (all but ``--ready``) for an in-process sweep of six 0.4 s jobs, each
appending ``<seed> <pid>`` to ``calls.log``."""


def test_two_runs_on_one_folder_split_the_jobs(tmp_path):
    """Two runs at once on one results folder compute each job once between them."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    runs = [subprocess.Popen([sys.executable, "-c", CHILD_SWEEP, str(tmp_path), *SHARED_SWEEP_ARGS,
                              "--ready", str(index)], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for index in range(2)]
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("ready-*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    (tmp_path / "go").touch()
    outputs = []
    for run in runs:
        stdout, stderr = run.communicate(timeout=180)
        assert run.returncode == 0, stderr[-3000:]
        outputs.append(json.loads(stdout.strip().splitlines()[-1]))
    calls = (tmp_path / "calls.log").read_text().split("\n")[:-1]
    assert sorted(int(line.split()[0]) for line in calls) == list(range(6))     # each job once
    assert sum(output["computed"] for output in outputs) == 6
    assert all(output["computed"] >= 1 for output in outputs), outputs          # both did some
    assert outputs[0]["results"] == outputs[1]["results"] == [{"seed_squared": s * s} for s in range(6)]
    assert not list((tmp_path / "results" / "shared").glob("*.claim"))


def write_claim(path: Path, pid: int, host: str, age_s: float = 0.0) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"pid": pid, "host": host, "started_utc": "2026-01-01T00:00:00Z"}))
    if age_s:
        os.utime(path, (time.time() - age_s, time.time() - age_s))


def test_stale_claims_are_broken_and_live_ones_waited_for(tmp_path, caplog):
    """A claim whose pid is gone on this host, or that is older than the timeout, is broken;
    a live one is waited for: its record is read, or the job computed here once the claim goes."""
    results = tmp_path / "results"
    jobs = [Job("claims", "toy", "m", None, 1.0, seed, "quick") for seed in range(4)]
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True).stdout.strip()
    write_claim(claim_path(result_path(jobs[0], results)), int(dead), socket.gethostname())
    write_claim(claim_path(result_path(jobs[1], results)), 1, "another-host", age_s=120)
    with caplog.at_level(logging.WARNING, logger=sweep.__name__):
        first = sweep.run_jobs(jobs[:2], echo_job, results_dir=results, progress=False, claim_timeout_s=60)
    assert first.n_computed == 2 and caplog.text.count("breaking the stale claim") == 2
    assert "is not running" in caplog.text and "not refreshed for" in caplog.text

    # A live claim (this process, fresh): waited for; another "run" writes the record meanwhile.
    live = claim_path(result_path(jobs[2], results))
    write_claim(live, os.getpid(), socket.gethostname())
    elsewhere = tmp_path / "elsewhere"
    sweep.run_jobs([jobs[2]], echo_job, results_dir=elsewhere, progress=False)

    def finish_elsewhere():
        time.sleep(1.0)
        shutil.copyfile(result_path(jobs[2], elsewhere), result_path(jobs[2], results))
        live.unlink()

    threading.Thread(target=finish_elsewhere).start()
    waited = sweep.run_jobs([jobs[2]], echo_job, results_dir=results, progress=False)
    assert (waited.n_computed, waited.n_by_other_runs, waited.n_cached) == (0, 1, 1)
    assert "by another run" in waited.summary()

    # A live claim released without a record (that run failed): computed here.
    live = claim_path(result_path(jobs[3], results))
    write_claim(live, os.getpid(), socket.gethostname())
    threading.Timer(1.0, live.unlink).start()
    released = sweep.run_jobs([jobs[3]], echo_job, results_dir=results, progress=False)
    assert (released.n_computed, released.n_by_other_runs) == (1, 0)
    assert not list((results / "claims").glob("*.claim"))
