"""The interval the verdicts use, and its measured coverage at the seed counts we run.

* :func:`welch_arrays`, :func:`welch_difference` -- Welch's t interval of ``mean(a) - mean(b)``
  over seeds with Hsu's ``min(n_a, n_b) - 1`` degrees of freedom, each arm's variance floored at
  the binomial variance of its episodes where the values are success rates (:data:`INTERVAL_METHOD`).
* :func:`simulate_success_percent`, :func:`interval_coverage`, :func:`coverage_summary` -- the
  coverage of an interval on simulated seeds (Beta seed effects plus binomial episodes), and
  :func:`percentile_bootstrap_arrays`, the old interval, to compare with.
* :func:`contrast_arrays`, :func:`contrast_interval`, :func:`pooled_coverage_summary` -- a
  weighted sum of cell means (the pooled contrasts) and its coverage.

Why this interval: ``docs/decisions.md``, "Verdicts: intervals and the claim rule (issue 24)".
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Callable

import numpy as np
import scipy.stats

from latentpi_lite import validate
from latentpi_lite.core import statistics


# --------------------------------------------------------------------------- Welch interval (the verdicts')

INTERVAL_METHOD = "welch_hsu_binomial_floor"
"""The name of the interval the verdicts use (:func:`welch_difference` with its defaults)."""

INTERVAL_DESCRIPTION = ("unequal-variance (Welch) t interval of the difference of means over model seeds, "
                        "with Hsu's conservative min(n_a, n_b) − 1 degrees of freedom and each arm's "
                        "variance at least the binomial variance of its test episodes where the values "
                        "are success rates")
"""One sentence for the report."""


def binomial_variance_percent(mean_percent, n_episodes: int):
    """Variance (points^2) of one model's success % over ``n_episodes`` Bernoulli episodes at rate
    ``mean_percent`` (clipped to [0, 100]): ``m (100 - m) / n``; array in, array out."""
    n_episodes = validate.check_count(n_episodes, "n_episodes", 1)
    m = np.clip(np.asarray(mean_percent, dtype=float), 0.0, 100.0)
    return m * (100.0 - m) / n_episodes


DF_RULES = ("hsu", "satterthwaite")
"""Degrees of freedom of :func:`welch_arrays`: ``"hsu"`` ``min(na, nb) - 1`` (conservative whatever
the variance ratio), ``"satterthwaite"`` the Welch-Satterthwaite approximation."""


def welch_arrays(a, b, n_episodes: int | None = None, df_rule: str = "hsu"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mean_diff, se, df)`` of ``mean(a) - mean(b)`` along the last axis, vectorised.

    ``a (..., na)``, ``b (..., nb)`` (``na, nb >= 2``; leading shapes broadcast): per-seed values.
    Each arm's sample variance (``ddof=1``) is floored at :func:`binomial_variance_percent` of its
    mean when ``n_episodes`` is given (the values are success rates, %, over that many episodes per
    model): the episode noise is known to be there even when three seeds happen to tie. ``se`` =
    ``sqrt(va/na + vb/nb)``; ``df`` by ``df_rule`` (:data:`DF_RULES`; Satterthwaite's is
    ``na + nb - 2`` where ``se`` is 0).
    """
    if df_rule not in DF_RULES:
        raise ValueError(f"df_rule must be one of {DF_RULES}, got {df_rule!r}")
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    na, nb = a.shape[-1], b.shape[-1]
    if na < 2 or nb < 2:
        raise ValueError(f"welch_arrays needs >= 2 values per arm, got {na} and {nb}")
    va, vb = a.var(axis=-1, ddof=1), b.var(axis=-1, ddof=1)
    if n_episodes is not None:
        va = np.maximum(va, binomial_variance_percent(a.mean(axis=-1), n_episodes))
        vb = np.maximum(vb, binomial_variance_percent(b.mean(axis=-1), n_episodes))
    qa, qb = va / na, vb / nb
    total = qa + qb
    denominator = qa ** 2 / (na - 1) + qb ** 2 / (nb - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        df = np.where(denominator > 0, total ** 2 / np.where(denominator > 0, denominator, 1.0), na + nb - 2.0)
    if df_rule == "hsu":
        df = np.full(np.shape(total), min(na, nb) - 1.0)
    return a.mean(axis=-1) - b.mean(axis=-1), np.sqrt(total), df


def welch_interval_arrays(a, b, confidence: float = 0.95, n_episodes: int | None = None, df_rule: str = "hsu"
                          ) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of the two-sided Welch interval (:func:`welch_arrays`), vectorised over leading axes."""
    confidence = statistics.check_confidence(confidence)
    diff, se, df = welch_arrays(a, b, n_episodes, df_rule)
    half = scipy.stats.t.ppf((1 + confidence) / 2, df) * se
    return diff - half, diff + half


def welch_difference(a, b, confidence: float = 0.95, n_episodes: int | None = None, df_rule: str = "hsu") -> dict:
    """The verdicts' interval of ``mean(a) - mean(b)`` (:data:`INTERVAL_METHOD`).

    ``a (na,)``, ``b (nb,)``: per-seed values (``>= 2`` each; different seeds train different
    models, so the arms are independent). Returns ``mean_diff``, ``ci_low``, ``ci_high``, ``se``,
    ``df``, ``confidence`` and ``method``. Its coverage at 3, 5 and 10 seeds is measured by
    :func:`coverage_summary` (docs/decisions.md, issue 24).
    """
    a = statistics.check_sample(a, "a")
    b = statistics.check_sample(b, "b")
    diff, se, df = welch_arrays(a, b, n_episodes, df_rule)
    low, high = welch_interval_arrays(a, b, confidence, n_episodes, df_rule)
    method = f"welch_{df_rule}" + ("_binomial_floor" if n_episodes is not None else "")   # INTERVAL_METHOD with both
    return {"mean_diff": float(diff), "ci_low": float(low), "ci_high": float(high), "se": float(se),
            "df": float(df), "confidence": statistics.check_confidence(confidence), "method": method}


# --------------------------------------------------------------------------- measured coverage

COVERAGE_SUCCESS_PAIRS = ((0.6, 0.6), (0.8, 0.8), (0.75, 0.9), (0.9, 0.97), (0.6, 0.97), (0.97, 0.97))
"""The true success rates of the two arms the coverage is measured at (the range of ours, 0.6-0.97)."""
COVERAGE_SEED_STDS = (0.0, 2.0, 4.0, 6.0)
"""Seed-to-seed std of the true success rate (points) each arm is simulated with (ours: 0-6 beyond the episodes')."""
COVERAGE_EPISODES = 100
"""Test episodes per simulated model, as in our evaluation."""


def beta_shapes(success: float, seed_std_points: float) -> tuple[float, float] | None:
    """Beta ``(alpha, beta)`` with mean ``success`` and std ``seed_std_points / 100``; None where
    that std needs a shape below 1 (a J-shaped spread, piled at 0 or 1, unlike seeds); ``(inf, inf)`` at std 0."""
    if seed_std_points == 0:
        return float("inf"), float("inf")
    variance = (seed_std_points / 100.0) ** 2
    k = success * (1 - success) / variance - 1
    shapes = (success * k, (1 - success) * k)
    return shapes if min(shapes) >= 1 else None


def coverage_grid() -> list[tuple[float, float, float, float]]:
    """``(success_a, std_a, success_b, std_b)`` over :data:`COVERAGE_SUCCESS_PAIRS` x
    :data:`COVERAGE_SEED_STDS`\\ ^2, leaving out stds :func:`beta_shapes` rejects."""
    return [(pa, sa, pb, sb) for pa, pb in COVERAGE_SUCCESS_PAIRS for sa in COVERAGE_SEED_STDS
            for sb in COVERAGE_SEED_STDS if beta_shapes(pa, sa) and beta_shapes(pb, sb)]


def simulate_success_percent(rng: np.random.Generator, success: float, seed_std_points: float, n_seeds: int,
                             n_repeats: int, n_episodes: int = COVERAGE_EPISODES) -> np.ndarray:
    """``(n_repeats, n_seeds)`` simulated per-model success rates (%): each model's true rate drawn
    from a Beta with mean ``success`` and std ``seed_std_points`` (the seed effect), then
    ``n_episodes`` Bernoulli episodes at that rate. The mean of every value is ``100 success``."""
    shapes = beta_shapes(success, seed_std_points)
    if shapes is None:
        raise ValueError(f"seed std {seed_std_points!r} points is too wide for success {success!r} (see beta_shapes)")
    size = (validate.check_count(n_repeats, "n_repeats", 1), validate.check_count(n_seeds, "n_seeds", 1))
    rates = np.full(size, float(success)) if seed_std_points == 0 else rng.beta(*shapes, size=size)
    return 100.0 * rng.binomial(validate.check_count(n_episodes, "n_episodes", 1), rates) / n_episodes


def interval_coverage(interval: Callable, n_seeds: int, n_repeats: int = 4000, seed: int = 0,
                      n_episodes: int = COVERAGE_EPISODES) -> np.ndarray:
    """Coverage of the true ``100 (success_a - success_b)`` at each :func:`coverage_grid` configuration.

    ``interval(a (R, n), b (R, n)) -> (low (R,), high (R,))``: a vectorised interval of
    ``mean(a) - mean(b)``. ``n_seeds`` per arm, ``n_repeats`` simulated experiments per
    configuration, drawn from ``np.random.default_rng([seed, n_seeds])``. Returns ``(G,)`` shares.
    """
    rng = np.random.default_rng([seed, validate.check_count(n_seeds, "n_seeds", 2)])
    shares = []
    for pa, sa, pb, sb in coverage_grid():
        a = simulate_success_percent(rng, pa, sa, n_seeds, n_repeats, n_episodes)
        b = simulate_success_percent(rng, pb, sb, n_seeds, n_repeats, n_episodes)
        low, high = interval(a, b)
        truth = 100.0 * (pa - pb)
        shares.append(float(np.mean((low <= truth) & (truth <= high))))
    return np.array(shares)


def verdict_interval(a, b, confidence: float = 0.95, n_episodes: int | None = COVERAGE_EPISODES):
    """The verdicts' interval (:func:`welch_interval_arrays` with the binomial floor), vectorised."""
    return welch_interval_arrays(a, b, confidence, n_episodes)


def percentile_bootstrap_arrays(a, b, confidence: float = 0.95, n_resamples: int = 1000, seed: int = 0):
    """The percentile bootstrap interval of ``mean(a) - mean(b)`` for each row of ``a (R, na)``,
    ``b (R, nb)``, vectorised (the old verdicts' interval, for comparing coverage)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    rng = np.random.default_rng(seed)
    rows = np.arange(a.shape[0])[:, None, None]
    means_a = a[rows, rng.integers(0, a.shape[1], (a.shape[0], n_resamples, a.shape[1]))].mean(-1)
    means_b = b[rows, rng.integers(0, b.shape[1], (b.shape[0], n_resamples, b.shape[1]))].mean(-1)
    low, high = np.quantile(means_a - means_b, [(1 - confidence) / 2, (1 + confidence) / 2], axis=1)
    return low, high


COVERAGE_SEEDS = (3, 5, 10)
"""The seeds per arm the coverage is measured at."""


def coverage_summary(interval: Callable = verdict_interval, seeds: Sequence[int] = COVERAGE_SEEDS,
                     n_repeats: int = 4000, seed: int = 0) -> dict[int, dict]:
    """``{n_seeds: {"min", "mean", "worst", "n_configurations"}}``: :func:`interval_coverage` over the grid
    (``worst``: the ``(success_a, std_a, success_b, std_b)`` of the minimum). Seeded: the same numbers each call."""
    grid = coverage_grid()
    summary = {}
    for n in seeds:
        shares = interval_coverage(interval, n, n_repeats, seed)
        summary[int(n)] = {"min": float(shares.min()), "mean": float(shares.mean()),
                           "worst": grid[int(np.argmin(shares))], "n_configurations": len(grid)}
    return summary


# --------------------------------------------------------------------------- pooled contrasts

def contrast_arrays(cells: Sequence, weights, n_episodes: int | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(estimate, se, df)`` of ``sum_c w_c mean(cells[c])``, vectorised over leading axes.

    ``cells``: per-seed values of independent sets of models, ``(..., n_c)`` each (``n_c >= 2``);
    ``weights (C,)``. Each cell's variance is floored as in :func:`welch_arrays`; ``se`` =
    ``sqrt(sum w_c^2 v_c / n_c)``, ``df`` the Welch-Satterthwaite degrees of freedom of that sum
    (with two cells and weights +1, -1: :func:`welch_arrays`' Satterthwaite df).
    """
    weights = np.asarray(weights, dtype=float)
    if len(cells) != weights.shape[0] or len(cells) == 0:
        raise ValueError(f"contrast_arrays needs one weight per cell, got {len(cells)} cells and {weights.shape} weights")
    estimate, terms, dfs = 0.0, [], []
    for cell, weight in zip(cells, weights):
        cell = np.asarray(cell, dtype=float)
        n = cell.shape[-1]
        if n < 2:
            raise ValueError(f"contrast_arrays needs >= 2 values per cell, got {n}")
        variance = cell.var(axis=-1, ddof=1)
        if n_episodes is not None:
            variance = np.maximum(variance, binomial_variance_percent(cell.mean(axis=-1), n_episodes))
        estimate = estimate + weight * cell.mean(axis=-1)
        terms.append(weight ** 2 * variance / n)
        dfs.append(n - 1)
    total = sum(terms)
    denominator = sum(term ** 2 / df for term, df in zip(terms, dfs))
    with np.errstate(divide="ignore", invalid="ignore"):
        df = np.where(denominator > 0, total ** 2 / np.where(denominator > 0, denominator, 1.0), float(sum(dfs)))
    return estimate, np.sqrt(total), df


def contrast_interval(cells: Sequence, weights, confidence: float = 0.95, n_episodes: int | None = None) -> dict:
    """The interval of a pooled contrast (:func:`contrast_arrays`): ``estimate``, ``ci_low``,
    ``ci_high``, ``se``, ``df``, ``confidence``. Its coverage: :func:`pooled_coverage_summary`."""
    confidence = statistics.check_confidence(confidence)
    estimate, se, df = contrast_arrays([statistics.check_sample(c, f"cells[{i}]") for i, c in enumerate(cells)],
                                       weights, n_episodes)
    half = scipy.stats.t.ppf((1 + confidence) / 2, df) * se
    return {"estimate": float(estimate), "ci_low": float(estimate - half), "ci_high": float(estimate + half),
            "se": float(se), "df": float(df), "confidence": confidence}


POOLED_STRATA = 7
"""Strata (pairs of cells) per simulated pooled contrast: as many as Tables Ia + Ib give latent PI - latent P."""
POOLED_DRAWS = 12
"""Random sets of :data:`POOLED_STRATA` grid configurations the pooled coverage is measured on."""


def pooled_coverage_summary(seeds: Sequence[int] = COVERAGE_SEEDS, n_repeats: int = 2000, seed: int = 0,
                            n_episodes: int = COVERAGE_EPISODES, confidence: float = 0.95) -> dict[int, dict]:
    """Coverage of :func:`contrast_interval` for the mean over :data:`POOLED_STRATA` strata of
    ``mean(a_k) - mean(b_k)``, each stratum a :func:`coverage_grid` configuration (drawn,
    :data:`POOLED_DRAWS` times, from ``np.random.default_rng([seed, n, 1])``), simulated as in
    :func:`interval_coverage`. ``{n_seeds: {"min", "mean", "n_configurations"}}``."""
    grid = coverage_grid()
    summary = {}
    weights = np.concatenate([np.full(POOLED_STRATA, 1.0 / POOLED_STRATA), np.full(POOLED_STRATA, -1.0 / POOLED_STRATA)])
    for n in seeds:
        rng = np.random.default_rng([seed, validate.check_count(n, "n_seeds", 2), 1])
        shares = []
        for _ in range(POOLED_DRAWS):
            configs = [grid[i] for i in rng.choice(len(grid), POOLED_STRATA, replace=False)]
            a_cells = [simulate_success_percent(rng, pa, sa, n, n_repeats, n_episodes) for pa, sa, _, _ in configs]
            b_cells = [simulate_success_percent(rng, pb, sb, n, n_repeats, n_episodes) for _, _, pb, sb in configs]
            estimate, se, df = contrast_arrays(a_cells + b_cells, weights, n_episodes)
            half = scipy.stats.t.ppf((1 + confidence) / 2, df) * se
            truth = 100.0 * np.mean([pa - pb for pa, _, pb, _ in configs])
            shares.append(float(np.mean((estimate - half <= truth) & (truth <= estimate + half))))
        summary[int(n)] = {"min": float(min(shares)), "mean": float(np.mean(shares)), "n_configurations": POOLED_DRAWS}
    return summary
