"""How fast is FetchPush evaluation compared with the simulator itself?

Prints, measured in the same run on the same model:

* raw MuJoCo: ``mj_step(model, data, nstep=n_substeps)`` calls per second, i.e. the env-step rate
  the physics alone allows (the ceiling);
* ``env.step`` through gymnasium's wrappers (the obvious way to evaluate), env-steps/s;
* :func:`latentpi_lite.tasks.fetchpush.evaluation.evaluate` (lockstep batch, fast observation reader) with a zero
  policy and with the scripted expert policy, env-steps/s;

and each rate divided by the raw one: that ratio is the figure of merit (1.0 = no overhead).
Times are this process's CPU time (``time.process_time``), not wall time, and each figure is the
best of ``--repeats`` interleaved runs: on a shared machine wall time measures the neighbours.

    python benchmarks/bench_fetchpush_eval.py [--episodes 50] [--batch-size 25] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from latentpi_lite.tasks.fetchpush import env as fetchpush_env, evaluation as fetchpush_eval  # noqa: E402


def raw_mj_step_rate(env, n_calls: int) -> float:
    """``mj_step(nstep=n_substeps)`` calls per second on the env's own episodes (zero action).

    Only the ``mj_step`` calls are timed; the env's action code (which re-centres the mocap on
    the gripper) and step callback (which pins the blocked fingers) run untimed between them, so
    the physics sees the same states as a zero-action episode. (Without the mocap re-centring
    the weld keeps pulling toward a stale target and ``mj_step`` runs ~40 % slower: not a fair
    ceiling.)
    """
    zero_action = np.zeros(fetchpush_env.ENV_ACTION_DIM)
    unwrapped = env.unwrapped
    model, data = unwrapped.model, unwrapped.data
    elapsed = 0.0
    for first in range(0, n_calls, fetchpush_env.EPISODE_STEPS):
        env.reset(seed=first)
        for _ in range(min(fetchpush_env.EPISODE_STEPS, n_calls - first)):
            unwrapped._set_action(zero_action)
            start = time.process_time()
            mujoco.mj_step(model, data, nstep=unwrapped.n_substeps)
            elapsed += time.process_time() - start
            unwrapped._step_callback()
    return n_calls / elapsed


def gym_step_rate(env, n_episodes: int) -> float:
    """env-steps/s of plain ``env.step`` (wrappers, dict observation) with a zero action."""
    action = np.zeros(fetchpush_env.ENV_ACTION_DIM)
    start = time.process_time()
    for k in range(n_episodes):
        env.reset(seed=k)
        for _ in range(fetchpush_env.EPISODE_STEPS):
            env.step(action)
    return n_episodes * fetchpush_env.EPISODE_STEPS / (time.process_time() - start)


def evaluate_rate(policy, n_episodes: int, batch_size: int, envs) -> float:
    start = time.process_time()
    fetchpush_eval.evaluate(policy, n_episodes, seed=0, batch_size=batch_size, envs=envs)
    return n_episodes * fetchpush_env.EPISODE_STEPS / (time.process_time() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--batch-size", type=int, default=25)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    env = fetchpush_env.make_env()
    envs = fetchpush_env.FetchPushBatch(args.batch_size)
    n_substeps = env.unwrapped.n_substeps
    rates: dict[str, list[float]] = {"raw": [], "gym": [], "zero": [], "expert": []}
    for _ in range(args.repeats):       # interleaved, so a busy moment hits every figure alike
        rates["raw"].append(raw_mj_step_rate(env, args.episodes * fetchpush_env.EPISODE_STEPS))
        rates["gym"].append(gym_step_rate(env, args.episodes))
        rates["zero"].append(evaluate_rate(fetchpush_eval.ZeroPolicy(), args.episodes, args.batch_size, envs))
        rates["expert"].append(evaluate_rate(fetchpush_eval.ExpertPolicy(), args.episodes, args.batch_size, envs))
    best = {name: max(values) for name, values in rates.items()}
    raw = best["raw"]
    print(f"FetchPush-v4, n_substeps={n_substeps}, {args.episodes} episodes x {fetchpush_env.EPISODE_STEPS} "
          f"steps, batch {args.batch_size}, best of {args.repeats}, CPU time")
    print(f"{'path':44s} {'env-steps/s':>12s} {'/ raw':>7s}")
    rows = [
        ("raw mj_step(nstep=n_substeps)", "raw"),
        ("gym env.step (wrappers, dict obs)", "gym"),
        ("evaluate(ZeroPolicy), lockstep batch", "zero"),
        ("evaluate(ExpertPolicy), lockstep batch", "expert"),
    ]
    for label, key in rows:
        print(f"{label:44s} {best[key]:12.0f} {best[key] / raw:7.2f}")
    print(f"(raw mj_step itself: {raw * n_substeps:.0f} physics steps/s)")


if __name__ == "__main__":
    main()
