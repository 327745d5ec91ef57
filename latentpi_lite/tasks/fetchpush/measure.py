"""The scripted expert's measurement (not a test): ``python -m latentpi_lite.tasks.fetchpush``.

:func:`measure_expert` gives the randomised expert's success on fresh test seeds (as in
collection), the nominal expert's through :func:`evaluate`, and the nominal expert's success per
noise level the caller gives (raw units: no per-channel scale); :func:`main` prints them as JSON with the noise curve's robustness AUC (the values
measured: docs/decisions.md, 'Tasks').
"""

from __future__ import annotations

import json

import numpy as np

from latentpi_lite.core.metrics import robustness_auc
from latentpi_lite.tasks.fetchpush.demonstrations import run_expert_episodes
from latentpi_lite.tasks.fetchpush.env import DEFAULT_TEST_SEED, shared_batch
from latentpi_lite.tasks.fetchpush.evaluation import ExpertPolicy, evaluate, evaluate_noise_curve


def measure_expert(n_seeds: int = 200, seed: int = DEFAULT_TEST_SEED, noise_levels=None,
                   n_noise_episodes: int = 100) -> dict:
    """The expert's success on fresh seeds (randomised, as in collection, and nominal via
    :func:`evaluate`) and the nominal expert's success per level of ``noise_levels`` (raw units;
    None: no noise curve)."""
    n_success = 0
    for first in range(seed, seed + n_seeds, 25):
        n_success += int(run_expert_episodes(np.arange(first, min(first + 25, seed + n_seeds)),
                                             shared_batch(25))[2].sum())
    nominal = evaluate(ExpertPolicy(), n_seeds, seed)
    curve = [] if noise_levels is None else evaluate_noise_curve(ExpertPolicy(), noise_levels, n_noise_episodes, seed)
    return {
        "randomised_expert_success": n_success / n_seeds,
        "nominal_expert_success": nominal.success_rate,
        "noise_curve_percent": {float(r.obs_noise_std): r.success_percent for r in curve},
    }


def main(argv: list[str] | None = None) -> None:
    """The command line: measure the expert and print the results."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m latentpi_lite.tasks.fetchpush",
                                     description="Measure the scripted expert (success, noise curve).")
    parser.add_argument("--seeds", type=int, default=200, help="fresh seeds for the success rate")
    parser.add_argument("--noise-episodes", type=int, default=100, help="episodes per noise level")
    parser.add_argument("--noise-levels", type=float, nargs="+", default=None,
                        help="noise stds (raw units, from 0) for the expert's noise curve (default: none)")
    args = parser.parse_args(argv)
    measured = measure_expert(args.seeds, noise_levels=args.noise_levels, n_noise_episodes=args.noise_episodes)
    print(json.dumps(measured, indent=2))
    levels = list(measured["noise_curve_percent"])
    if len(levels) < 2:
        return
    print("robustness AUC of the nominal expert:",
          round(robustness_auc(levels, list(measured["noise_curve_percent"].values())), 2))
