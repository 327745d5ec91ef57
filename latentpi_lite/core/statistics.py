"""Statistics over trained models (seeds): mean +- std, bootstrap intervals, power.

* :func:`mean_std`, :func:`format_mean_std` -- the tables' "mean +- std" over trained models.
* :func:`bootstrap_ci`, :func:`bootstrap_difference` -- percentile bootstrap intervals, the same as
  ``scipy.stats.bootstrap(method="percentile")`` on the same resamples
  (:func:`bootstrap_resample_indices` exposes ours, :func:`percentile_interval` is the last step).
* :func:`probability_of_improvement` -- P(a seed of A scores above a seed of B), the Mann-Whitney
  U / (n m) that rliable and imitation report.
* :func:`pooled_std`, :func:`two_sample_power`, :func:`detectable_difference`,
  :func:`seeds_to_detect` -- what a two-sample t-test over our seeds can detect (80 % power,
  two-sided alpha = 0.05), from the noncentral t distribution.
The interval the verdicts use and its measured coverage are in :mod:`latentpi_lite.core.intervals`;
the verdict vocabulary and the claim rule in :mod:`latentpi_lite.experiments.claim_rule`.

Every function checks its input where it enters and raises ``ValueError`` naming the offending
value or shape (:func:`as_finite_array` is that check for arrays, shared with
:mod:`latentpi_lite.core.metrics`).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Callable

import numpy as np
import scipy.optimize
import scipy.stats

from latentpi_lite import validate

# Bootstrap resamples are drawn in chunks of at most this many indices, so 10_000 resamples of a
# large sample do not allocate one huge index array.
_BOOTSTRAP_CHUNK_ELEMENTS = 4_000_000

MAX_SEEDS_SEARCHED = 1_000_000
""":func:`seeds_to_detect` gives up (returns None) beyond this many seeds per arm."""


# --------------------------------------------------------------------------- input checks


def as_finite_array(values, name: str, ndim: int | None = None) -> np.ndarray:
    array = np.asarray(values, dtype=float)
    if ndim is not None and array.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got shape {array.shape}")
    if array.size == 0:
        raise ValueError(f"{name} is empty (shape {array.shape})")
    if not np.all(np.isfinite(array)):
        bad = np.argwhere(~np.isfinite(array))[0]
        raise ValueError(f"{name} has a non-finite entry {array[tuple(bad)]!r} at index {tuple(bad)}")
    return array


def _check_probability(value: float, name: str) -> float:
    if isinstance(value, bool) or not (isinstance(value, (float, int)) and 0.0 < float(value) < 1.0):
        raise ValueError(f"{name} must be in (0, 1), got {value!r}")
    return float(value)


def check_confidence(confidence: float) -> float:
    """``float(confidence)`` if in (0, 1), else ValueError naming it."""
    return _check_probability(confidence, "confidence")


def _check_n_resamples(n_resamples: int) -> int:
    return validate.check_count(n_resamples, "n_resamples", 1)


# --------------------------------------------------------------------------- over seeds


def mean_std(values) -> tuple[float, float]:
    """``(mean, sample std)`` of per-model values, for the tables' "mean +- std".

    The std is the sample standard deviation (``ddof=1``), the usual choice when the values are a
    few trained models drawn from the training procedure. With a single value it is undefined and
    returned as ``nan`` (the quick profile may train one model).
    """
    array = as_finite_array(values, "values", ndim=1)
    std = float(np.std(array, ddof=1)) if array.shape[0] > 1 else float("nan")
    return float(np.mean(array)), std


def format_mean_std(values, digits: int = 2) -> str:
    """``"84.40 ± 2.86"`` (``ddof=1``, see :func:`mean_std`); just ``"84.40"`` for a single value."""
    mean, std = mean_std(values)
    if np.isnan(std):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


# --------------------------------------------------------------------------- bootstrap


def _index_chunks(n: int, n_resamples: int, rng: np.random.Generator) -> Iterator[np.ndarray]:
    """Resample indices ``(k, n)`` in chunks of k rows, drawn with ``rng.integers(0, n, (k, n))``."""
    chunk = max(1, _BOOTSTRAP_CHUNK_ELEMENTS // n)
    for start in range(0, n_resamples, chunk):
        yield rng.integers(0, n, size=(min(chunk, n_resamples - start), n))


def bootstrap_resample_indices(n: int, n_resamples: int, rng: np.random.Generator) -> np.ndarray:
    """``(n_resamples, n)`` with-replacement resample indices into a sample of size ``n``.

    The exact indices :func:`bootstrap_ci` (and :func:`bootstrap_difference`, for ``a`` then
    ``b``) draws from ``rng = np.random.default_rng(seed)``; pass them back as
    ``resample_indices`` to bootstrap on chosen resamples (e.g. the ones scipy drew).
    """
    n = validate.check_count(n, "n", 1)
    n_resamples = _check_n_resamples(n_resamples)
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a np.random.Generator, got {type(rng).__name__}")
    return np.concatenate(list(_index_chunks(n, n_resamples, rng)))


def _check_indices(indices, n: int, name: str) -> np.ndarray:
    array = np.asarray(indices)
    if array.ndim != 2 or array.shape[0] < 1 or array.shape[1] != n:
        raise ValueError(f"{name} must have shape (n_resamples, {n}), got {array.shape}")
    if not np.issubdtype(array.dtype, np.integer) or array.min() < 0 or array.max() >= n:
        raise ValueError(f"{name} must hold integer indices in [0, {n}), got dtype {array.dtype}, "
                         f"range [{array.min()}, {array.max()}]")
    return array


def _resampled_statistic(values: np.ndarray, statistic: Callable, index_chunks) -> np.ndarray:
    """``statistic`` of each resample ``values[indices]``, over chunks of indices ``(k, n)`` -> ``(n_resamples,)``."""
    out = []
    for indices in index_chunks:
        resamples = values[indices]                                    # (k, n)
        try:
            stats = np.asarray(statistic(resamples, axis=-1), dtype=float)
        except TypeError as exc:
            raise ValueError(
                f"statistic {statistic!r} must accept an axis= argument like np.mean ({exc})"
            ) from exc
        if stats.shape != (indices.shape[0],):
            raise ValueError(f"statistic(resamples (k, n), axis=-1) must return shape (k,), got {stats.shape}")
        out.append(stats)
    return np.concatenate(out)


def _given_chunks(indices: np.ndarray) -> Iterator[np.ndarray]:
    chunk = max(1, _BOOTSTRAP_CHUNK_ELEMENTS // indices.shape[1])
    for start in range(0, indices.shape[0], chunk):
        yield indices[start:start + chunk]


def check_sample(values, name: str) -> np.ndarray:
    """``values`` as a finite 1-D float array of at least 2 values (per-seed values of one arm),
    else ValueError naming ``name``."""
    array = as_finite_array(values, name, ndim=1)
    if array.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 values to bootstrap, got {array.tolist()}")
    return array


def percentile_interval(replicates, confidence: float = 0.95) -> tuple[float, float]:
    """The ``(1 - confidence)/2`` and ``(1 + confidence)/2`` quantiles (linear interpolation,
    numpy's and scipy's default) of bootstrap replicate statistics ``(n_resamples,)``."""
    array = as_finite_array(replicates, "replicates", ndim=1)
    confidence = check_confidence(confidence)
    low, high = np.quantile(array, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(low), float(high)


def bootstrap_ci(values, statistic: Callable = np.mean, n_resamples: int = 10_000,
                 confidence: float = 0.95, seed: int = 0, resample_indices=None) -> dict:
    """Percentile bootstrap confidence interval of ``statistic(values)``.

    ================ ================== ======================================================
    argument         shape              meaning
    ================ ================== ======================================================
    values           ``(n,)``           e.g. one success rate per trained model, ``n >= 2``
    statistic        callable           a reduction accepting ``axis=`` (``np.mean``, ``np.median``)
    resample_indices ``(k, n)`` or None resamples to use instead of drawing ``n_resamples``
                                        from ``np.random.default_rng(seed)``
    returns          dict               ``estimate`` (statistic of ``values``), ``ci_low``,
                                        ``ci_high``, ``confidence``, ``n_resamples``
    ================ ================== ======================================================

    Resamples of size ``n`` are drawn with replacement (:func:`bootstrap_resample_indices`), and
    the interval is :func:`percentile_interval` of their statistics: on the same resamples it
    equals ``scipy.stats.bootstrap(..., method="percentile")``. With the five models per setting
    of the paper, the percentile interval is narrower than the true one (it cannot see variation
    beyond the five values): read it as a screen, not a guarantee.
    """
    array = check_sample(values, "values")
    confidence = check_confidence(confidence)
    if resample_indices is None:
        n_resamples = _check_n_resamples(n_resamples)
        chunks = _index_chunks(array.shape[0], n_resamples, np.random.default_rng(seed))
    else:
        indices = _check_indices(resample_indices, array.shape[0], "resample_indices")
        n_resamples, chunks = indices.shape[0], _given_chunks(indices)
    stats = _resampled_statistic(array, statistic, chunks)
    low, high = percentile_interval(stats, confidence)
    return {"estimate": float(statistic(array)), "ci_low": low, "ci_high": high,
            "confidence": confidence, "n_resamples": n_resamples}


def bootstrap_difference(a, b, n_resamples: int = 10_000, confidence: float = 0.95, seed: int = 0,
                         resample_indices=None) -> dict:
    """Bootstrap the difference of means ``mean(a) - mean(b)`` of two methods' per-seed values.

    ================ ========= ==========================================================
    argument         shape     meaning
    ================ ========= ==========================================================
    a                ``(na,)`` per-seed values of method A, ``na >= 2``
    b                ``(nb,)`` per-seed values of method B, ``nb >= 2`` (need not equal na)
    resample_indices pair      ``(indices_a (k, na), indices_b (k, nb))`` to use instead of
                               drawing from ``np.random.default_rng(seed)``, or None
    returns          dict      ``mean_diff`` = mean(a) - mean(b) of the data; ``ci_low``,
                               ``ci_high``: percentile interval of the replicate differences;
                               ``bootstrap_share_a_greater``: the share of replicates with
                               mean(a*) > mean(b*) (not the probability of improvement:
                               see :func:`probability_of_improvement`); ``confidence``;
                               ``n_resamples``
    ================ ========= ==========================================================

    The two groups are resampled independently (different seeds train different models, so
    there is no pairing): all of a's resamples, then all of b's, from one generator, as
    ``scipy.stats.bootstrap((a, b), ...)`` does.
    """
    a = check_sample(a, "a")
    b = check_sample(b, "b")
    confidence = check_confidence(confidence)
    if resample_indices is None:
        n_resamples = _check_n_resamples(n_resamples)
        rng = np.random.default_rng(seed)
        chunks_a = _index_chunks(a.shape[0], n_resamples, rng)
        means_a = _resampled_statistic(a, np.mean, chunks_a)           # a's draws first, then b's
        means_b = _resampled_statistic(b, np.mean, _index_chunks(b.shape[0], n_resamples, rng))
    else:
        if not (isinstance(resample_indices, (tuple, list)) and len(resample_indices) == 2):
            raise ValueError("resample_indices must be a pair (indices_a, indices_b), "
                             f"got {type(resample_indices).__name__}")
        indices_a = _check_indices(resample_indices[0], a.shape[0], "resample_indices[0]")
        indices_b = _check_indices(resample_indices[1], b.shape[0], "resample_indices[1]")
        if indices_a.shape[0] != indices_b.shape[0]:
            raise ValueError(f"resample_indices hold {indices_a.shape[0]} and {indices_b.shape[0]} resamples; "
                             "they must be equal")
        n_resamples = indices_a.shape[0]
        means_a = _resampled_statistic(a, np.mean, _given_chunks(indices_a))
        means_b = _resampled_statistic(b, np.mean, _given_chunks(indices_b))
    low, high = percentile_interval(means_a - means_b, confidence)
    return {"mean_diff": float(a.mean() - b.mean()), "ci_low": low, "ci_high": high,
            "bootstrap_share_a_greater": float(np.mean(means_a > means_b)),
            "confidence": confidence, "n_resamples": n_resamples}


# --------------------------------------------------------------------------- improvement and power


def probability_of_improvement(a, b) -> float:
    """P(A > B): the chance that a seed of A scores above a seed of B, ties counting 1/2.

    ``a (na,)``, ``b (nb,)`` -> ``U / (na nb)`` in ``[0, 1]``, with ``U`` the Mann-Whitney
    statistic of ``a`` (``scipy.stats.mannwhitneyu``): the probability of improvement as rliable
    and imitation define it. 0.5 means no difference; it says how often, not by how much.
    """
    a = as_finite_array(a, "a", ndim=1)
    b = as_finite_array(b, "b", ndim=1)
    u_statistic = scipy.stats.mannwhitneyu(a, b, method="asymptotic").statistic
    return float(u_statistic / (a.shape[0] * b.shape[0]))


def pooled_std(a, b) -> float:
    """Pooled sample std ``sqrt(((na-1) sa^2 + (nb-1) sb^2) / (na + nb - 2))`` of ``a (na,)`` and ``b (nb,)``
    (both >= 2): the std a two-sample t-test assumes both arms share."""
    a = check_sample(a, "a")
    b = check_sample(b, "b")
    pooled_var = ((a.shape[0] - 1) * a.var(ddof=1) + (b.shape[0] - 1) * b.var(ddof=1)) / (a.shape[0] + b.shape[0] - 2)
    return float(np.sqrt(pooled_var))


POWER_DF_RULES = ("pooled", "hsu")
"""Degrees of freedom of the t-test :func:`two_sample_power` prices: ``"pooled"`` ``n_a + n_b - 2``
(the equal-variance test), ``"hsu"`` ``min(n_a, n_b) - 1`` (the test of the verdicts' interval,
:func:`welch_difference`)."""


def _power_df(n_a: int, n_b: int, df_rule: str) -> int:
    if df_rule not in POWER_DF_RULES:
        raise ValueError(f"df_rule must be one of {POWER_DF_RULES}, got {df_rule!r}")
    return n_a + n_b - 2 if df_rule == "pooled" else min(n_a, n_b) - 1


def two_sample_power(effect_size: float, n_a: int, n_b: int, alpha: float = 0.05, df_rule: str = "pooled") -> float:
    """Power of the two-sided two-sample t-test at ``effect_size`` = difference / std.

    The statistic is noncentral t with ``n_a + n_b - 2`` degrees of freedom (``df_rule="hsu"``:
    ``min(n_a, n_b) - 1``, :data:`POWER_DF_RULES`) and noncentrality
    ``effect_size / sqrt(1/n_a + 1/n_b)``; power = P(|T| > t_{1 - alpha/2}). Where scipy's
    noncentral t returns no finite number (huge samples) the normal approximation is used.
    """
    if not (isinstance(effect_size, (int, float, np.floating)) and np.isfinite(effect_size)):
        raise ValueError(f"effect_size must be a finite number, got {effect_size!r}")
    n_a, n_b = validate.check_count(n_a, "n_a", 2), validate.check_count(n_b, "n_b", 2)
    alpha = _check_probability(alpha, "alpha")
    df = _power_df(n_a, n_b, df_rule)
    noncentrality = abs(float(effect_size)) / np.sqrt(1 / n_a + 1 / n_b)
    critical = scipy.stats.t.ppf(1 - alpha / 2, df)
    power = scipy.stats.nct.sf(critical, df, noncentrality) + scipy.stats.nct.cdf(-critical, df, noncentrality)
    if not np.isfinite(power):
        z = scipy.stats.norm.ppf(1 - alpha / 2)
        power = scipy.stats.norm.sf(z - noncentrality) + scipy.stats.norm.cdf(-z - noncentrality)
    return float(power)


def detectable_difference(n_a: int, n_b: int, std: float, power: float = 0.8, alpha: float = 0.05,
                          df_rule: str = "pooled") -> float:
    """The smallest true difference of means that ``n_a`` and ``n_b`` seeds detect with ``power``.

    Two-sided two-sample t-test at ``alpha`` (:func:`two_sample_power`), ``std`` the seeds'
    (pooled) std, in its units; 0 when ``std`` is 0.
    """
    if not (isinstance(std, (int, float, np.floating)) and np.isfinite(std) and std >= 0):
        raise ValueError(f"std must be a finite number >= 0, got {std!r}")
    power = _check_probability(power, "power")
    alpha = _check_probability(alpha, "alpha")
    if power <= alpha:
        raise ValueError(f"power must exceed alpha, got power={power!r}, alpha={alpha!r}")
    if std == 0:
        return 0.0
    high = 1.0
    while two_sample_power(high, n_a, n_b, alpha, df_rule) < power:
        high *= 2
    effect = scipy.optimize.brentq(lambda d: two_sample_power(d, n_a, n_b, alpha, df_rule) - power, 0.0, high,
                                   xtol=1e-12)
    return float(effect * std)


def seeds_to_detect(difference: float, std: float, power: float = 0.8, alpha: float = 0.05,
                    max_seeds: int = MAX_SEEDS_SEARCHED, df_rule: str = "pooled") -> int | None:
    """The fewest seeds per arm (equal arms, >= 2) at which a true ``difference`` is detected with ``power``.

    Same test as :func:`detectable_difference`; ``None`` when ``difference`` is 0 (no number of
    seeds detects it) or more than ``max_seeds`` would be needed.
    """
    for name, value in (("difference", difference), ("std", std)):
        if not (isinstance(value, (int, float, np.floating)) and np.isfinite(value)):
            raise ValueError(f"{name} must be a finite number, got {value!r}")
    if std < 0:
        raise ValueError(f"std must be >= 0, got {std!r}")
    power = _check_probability(power, "power")
    max_seeds = validate.check_count(max_seeds, "max_seeds", 2)
    if difference == 0:
        return None
    if std == 0:
        return 2
    effect = abs(float(difference)) / float(std)

    def enough(n: int) -> bool:
        return two_sample_power(effect, n, n, alpha, df_rule) >= power

    low, high = 1, 2                          # invariant: not enough at low (or low < 2), enough at high
    while not enough(high):
        if high >= max_seeds:
            return None
        low, high = high, min(2 * high, max_seeds)
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (low, middle) if enough(middle) else (middle, high)
    return high
