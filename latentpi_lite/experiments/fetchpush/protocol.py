"""What a FetchPush job measures beyond clean success: the noise protocol and Table III's disturbances.

:func:`evaluate_policy` rolls one trained policy out on the fixed test episodes: clean and at every
level of the observation-noise grid (Table II), and, for a Table III cell, at every level of each
disturbance kind. The noise at level ``s`` has std ``s x`` (the channel's std over all the
profile's training demonstrations) on each channel whose training std exceeds
:data:`fetchpush_eval.NOISE_CHANNEL_FLOOR`, and none elsewhere (:func:`fetchpush_eval.noise_channel_scale`);
the stds and the noised channels go into the result. A Table III cell's job carries its
disturbance grid as the param :data:`DISTURBANCE_PARAM` (set by
:func:`~latentpi_lite.experiments.fetchpush.tables.table_job` for those cells only, so the other
cells' keys and cost do not depend on Table III); :func:`split_disturbances` takes it off before
the settings are read. :data:`PROTOCOL_SCHEMA` and :func:`protocol_problems` check these entries.
Why the protocol is what it is: docs/decisions.md, 'FetchPush: the noise protocol' and
'Table III: disturbances'.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping

import numpy as np

from latentpi_lite import config
from latentpi_lite.core import metrics, schema
from latentpi_lite.runner.jobs import Job
from latentpi_lite.tasks.fetchpush import (
    disturbances as fetchpush_disturbances, env as fetchpush_env, evaluation as fetchpush_eval
)

#: The job param that holds a Table III cell's disturbance grid: ``((kind, (level, ...)), ...)``
#: in :data:`fetchpush_disturbances.DISTURBANCE_KINDS` order.
DISTURBANCE_PARAM = "disturbances"

#: What a noise level multiplies (``result["noise_units"]``): each noised channel's training std.
NOISE_UNITS = "training_std"

#: The entries :func:`evaluate_policy` adds to a job's result beside the clean and per-level
#: success: checked when present; ``disturbance_*`` are required of a job with a disturbance grid.
PROTOCOL_SCHEMA = {
    "noise_units": str,
    "noise_channel_floor": schema.Number(0),
    "noise_channel_std": schema.Array(1, low=0, shape=(fetchpush_env.OBS_DIM,)),
    "noise_channels": schema.ListOf(schema.Number(0, fetchpush_env.OBS_DIM - 1, integer=True)),
    "disturbance_levels": schema.MapOf(schema.Array(1, low=0)),
    "disturbance_success_percent": schema.MapOf(schema.Array(1, 0, 100)),
}


def disturbance_param(levels: Mapping[str, object]) -> tuple:
    """``{kind: levels}`` as the value of :data:`DISTURBANCE_PARAM` (checked; a hashable tuple)."""
    checked = fetchpush_disturbances.check_disturbance_levels(levels)
    return tuple((kind, kind_levels) for kind, kind_levels in checked.items())


def split_disturbances(job: Job) -> tuple[Job, dict[str, tuple[float, ...]]]:
    """The job without :data:`DISTURBANCE_PARAM` (what ``FetchPushSettings.from_job`` reads) and
    its disturbance grid ``{kind: levels}`` (empty when it has none)."""
    grid = fetchpush_disturbances.check_disturbance_levels(dict(job.param(DISTURBANCE_PARAM, ())))
    rest = tuple((name, value) for name, value in job.params if name != DISTURBANCE_PARAM)
    return dataclasses.replace(job, params=rest), grid


def evaluate_policy(policy: fetchpush_eval.BatchPolicy, train_observations: np.ndarray, noise_levels,
                    n_test_episodes: int, disturbance_grid: Mapping[str, tuple[float, ...]],
                    threads: int = 1) -> dict:
    """One policy on the test episodes (env seeds from ``fetchpush_env.DEFAULT_TEST_SEED``): clean and
    noisy (``noise_levels``, training-std units; ``train_observations (N, 28)`` set the unit), then
    under ``disturbance_grid`` (``{kind: levels}``, may be empty). Returns the result entries
    ``success_percent``, ``robustness_auc``, ``noise_levels``, ``success_percent_per_level``,
    ``noise_units``, ``noise_channel_floor``, ``noise_channel_std`` (28, raw units),
    ``noise_channels``, ``disturbance_levels``, ``disturbance_success_percent`` (``{kind: [%]}``),
    ``clean_success``, ``clean_final_distance_m`` and ``test_seed``. The policy's torch calls run on
    ``threads`` CPU threads (the jobs' count), so a notebook's evaluation rounds as a job's does."""
    with config.torch_threads(threads):
        return _evaluate_policy(policy, train_observations, noise_levels, n_test_episodes, disturbance_grid)


def _evaluate_policy(policy: fetchpush_eval.BatchPolicy, train_observations: np.ndarray, noise_levels,
                     n_test_episodes: int, disturbance_grid: Mapping[str, tuple[float, ...]]) -> dict:
    channel_std = np.asarray(train_observations, dtype=np.float64).std(axis=0)
    scale = fetchpush_eval.noise_channel_scale(train_observations, fetchpush_eval.NOISE_CHANNEL_FLOOR)
    curve = fetchpush_eval.evaluate_noise_curve(policy, noise_levels, n_test_episodes, fetchpush_env.DEFAULT_TEST_SEED,
                                           noise_scale=scale)
    disturbed = fetchpush_eval.evaluate_disturbances(policy, disturbance_grid, n_test_episodes,
                                                fetchpush_env.DEFAULT_TEST_SEED) if disturbance_grid else {}
    per_level = [result.success_percent for result in curve]
    return {
        "success_percent": per_level[0],
        "robustness_auc": metrics.robustness_auc(noise_levels, per_level),
        "noise_levels": [float(level) for level in noise_levels],
        "success_percent_per_level": per_level,
        "noise_units": NOISE_UNITS,
        "noise_channel_floor": fetchpush_eval.NOISE_CHANNEL_FLOOR,
        "noise_channel_std": channel_std.tolist(),
        "noise_channels": np.flatnonzero(scale).tolist(),
        "disturbance_levels": {kind: list(levels) for kind, levels in disturbance_grid.items()},
        "disturbance_success_percent": {kind: [result.success_percent for result in results]
                                        for kind, results in disturbed.items()},
        "clean_success": curve[0].success.tolist(),
        "clean_final_distance_m": np.round(curve[0].final_distance, 5).tolist(),
        "test_seed": fetchpush_env.DEFAULT_TEST_SEED,
    }


#: Relative tolerance of a stored number against its recomputation from the same record (both
#: come from the same float arithmetic, so they agree to rounding).
DERIVED_RTOL = 1e-9


def auc_problems(result: dict) -> list[str]:
    """Whether ``result["robustness_auc"]`` is :func:`metrics.robustness_auc` of the record's own
    ``noise_levels`` and ``success_percent_per_level`` (within :data:`DERIVED_RTOL`)."""
    try:
        recomputed = metrics.robustness_auc(result["noise_levels"], result["success_percent_per_level"])
    except ValueError as error:
        return [f"result.robustness_auc cannot be recomputed from noise_levels and success_percent_per_level ({error})"]
    if not math.isclose(result["robustness_auc"], recomputed, rel_tol=DERIVED_RTOL, abs_tol=1e-12):
        return [f"result.robustness_auc {result['robustness_auc']!r} is not the area under the record's own "
                f"success_percent_per_level over its noise_levels ({recomputed!r})"]
    return []


def episode_rate_problems(name: str, rates, n_episodes: int) -> list[str]:
    """The entries of ``rates`` (%) that are not a success rate over ``n_episodes`` episodes (a
    whole number of successes: ``k x 100 / n_episodes``), each named as ``name[i]``."""
    problems = []
    for index, rate in enumerate(rates):
        successes = rate * n_episodes / 100
        if abs(successes - round(successes)) > 1e-6:
            problems.append(f"{name}[{index}] = {rate!r} % is not a whole number of successes in {n_episodes} episodes")
    return problems


def protocol_problems(params: Mapping, result: dict) -> list[str]:
    """What is wrong with ``result``'s protocol entries (``params``: the job's params): their
    :data:`PROTOCOL_SCHEMA`; the noised channels must be those whose std exceeds the floor; the
    disturbance entries must be the job's grid (none or empty without one), one rate per level."""
    problems = schema.problems(result, {name: spec for name, spec in PROTOCOL_SCHEMA.items() if name in result})
    if problems:
        return problems
    if {"noise_channel_std", "noise_channels", "noise_channel_floor"} <= set(result):
        above = [i for i, std in enumerate(result["noise_channel_std"]) if std > result["noise_channel_floor"]]
        if result["noise_channels"] != above:
            problems.append(f"result.noise_channels {result['noise_channels']} are not the channels whose "
                            f"training std exceeds {result['noise_channel_floor']} ({above})")
    grid = {kind: [float(level) for level in levels] for kind, levels in params.get(DISTURBANCE_PARAM, ())}
    found_levels = result.get("disturbance_levels", None if grid else {})
    found_success = result.get("disturbance_success_percent", None if grid else {})
    if found_levels is None or found_success is None:
        return problems + [f"the job runs disturbances {list(grid)}: result lacks disturbance_levels or "
                           "disturbance_success_percent"]
    if list(found_levels) != list(grid) or list(found_success) != list(grid):
        problems.append(f"result's disturbance kinds {list(found_levels)} / {list(found_success)} are not "
                        f"the job's {list(grid)}")
    for kind, levels in grid.items():
        if found_levels.get(kind) != levels:
            problems.append(f"result.disturbance_levels.{kind} {found_levels.get(kind)} differ from the job's {levels}")
        elif len(found_success.get(kind, [])) != len(levels):
            problems.append(f"{len(found_success.get(kind, []))} {kind} success rates for {len(levels)} levels")
    return problems
