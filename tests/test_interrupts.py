"""Nothing is left running after an interrupt: SIGTERM, SIGINT or SIGKILL of a 2-worker loky sweep
(a child process running ``CHILD_SWEEP``) leaves no worker behind, and inside
``stop_workers_on_interrupt`` SIGTERM becomes a KeyboardInterrupt on which the workers are killed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import psutil
import pytest

from latentpi_lite.runner import sweep
from latentpi_lite.runner.backends import Terminated, stop_workers_on_interrupt
from latentpi_lite.runner.jobs import Job

from sweep_stand_ins import CHILD_SWEEP  # noqa: E402  (tests/ is on sys.path under pytest)

INTERRUPTED_SWEEP_ARGS = ["--experiment", "interrupted", "--n-jobs", "2", "--count", "4", "--sleep-s", "300",
                          "--started", "pid", "--stop-workers-on-interrupt"]
"""``CHILD_SWEEP``'s arguments for a 2-worker sweep of four 300 s jobs, each touching
``started-<worker pid>``, run inside ``stop_workers_on_interrupt``."""


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_no_worker_survives_a_signal_to_a_two_worker_run(tmp_path, signum):
    """SIGTERM / SIGINT / SIGKILL of a 2-worker loky sweep leaves no process behind."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    run = subprocess.Popen([sys.executable, "-c", CHILD_SWEEP, str(tmp_path), *INTERRUPTED_SWEEP_ARGS], env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(list(tmp_path.glob("started-*"))) < 2:
            assert run.poll() is None, run.stderr.read().decode()[-3000:]
            assert time.monotonic() < deadline, "the two workers did not start"
            time.sleep(0.2)
        descendants = psutil.Process(run.pid).children(recursive=True)
        worker_pids = {int(path.name.split("-")[1]) for path in tmp_path.glob("started-*")}
        assert worker_pids <= {process.pid for process in descendants}
        run.send_signal(signum)
        run.wait(timeout=60)
        _, alive = psutil.wait_procs(descendants, timeout=30)
        assert not alive, f"still running after {signal.Signals(signum).name}: {alive}"
        assert run.returncode != 0
        if signum != signal.SIGKILL:
            assert "KeyboardInterrupt" in run.stderr.read().decode() or signum == signal.SIGTERM
    finally:
        if run.poll() is None:
            os.killpg(run.pid, signal.SIGKILL)
        for process in locals().get("descendants", []):
            if process.is_running():
                process.kill()


def worker_pid(job):
    return {"pid": os.getpid()}


def test_sigterm_becomes_keyboard_interrupt_and_stops_the_loky_workers(tmp_path):
    """Inside stop_workers_on_interrupt (a reproduce stage) SIGTERM raises Terminated (a KeyboardInterrupt)
    instead of ending the process, and on it the loky workers are killed, not left idle."""
    jobs = [Job("workers", "toy", "m", None, 1.0, seed, "quick") for seed in range(4)]
    with pytest.raises(Terminated):
        with stop_workers_on_interrupt():
            records = sweep.run_jobs(jobs, worker_pid, results_dir=tmp_path, n_jobs=2, progress=False)
            workers = [psutil.Process(pid) for pid in {record["result"]["pid"] for record in records}]
            assert workers and all(worker.is_running() for worker in workers)   # idle, reusable
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)                                                     # the signal lands here
    _, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive
    assert signal.getsignal(signal.SIGTERM) == signal.SIG_DFL                 # handler removed
