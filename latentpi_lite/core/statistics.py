"""Statistics over trained models (seeds): mean +- std, percentile bootstrap intervals, claim verdicts.

* :func:`mean_std`, :func:`format_mean_std` -- the tables' "mean +- std" over trained models.
* :func:`bootstrap_ci`, :func:`bootstrap_difference`, :func:`claim_verdict` -- percentile bootstrap
  intervals and the rule that turns one into "reproduced" / "not reproduced" / "inconclusive".

Every function checks its input where it enters and raises ``ValueError`` naming the offending
value or shape (:func:`as_finite_array` is that check for arrays, shared with
:mod:`latentpi_lite.core.metrics`).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

VERDICTS = ("reproduced", "not reproduced", "inconclusive")
CLAIM_DIRECTIONS = ("greater", "less", "equal_or_greater", "equal_or_less", "equal")

# Bootstrap resamples are drawn in chunks of at most this many indices, so 10_000 resamples of a
# large sample do not allocate one huge index array.
_BOOTSTRAP_CHUNK_ELEMENTS = 4_000_000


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


def _check_confidence(confidence: float) -> float:
    if not (isinstance(confidence, (float, int)) and 0.0 < float(confidence) < 1.0):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return float(confidence)


def _check_n_resamples(n_resamples: int) -> int:
    if isinstance(n_resamples, bool) or not isinstance(n_resamples, (int, np.integer)) or n_resamples < 1:
        raise ValueError(f"n_resamples must be an int >= 1, got {n_resamples!r}")
    return int(n_resamples)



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


def _resampled_statistic(values: np.ndarray, statistic: Callable, n_resamples: int,
                         rng: np.random.Generator) -> np.ndarray:
    """``statistic`` of ``n_resamples`` with-replacement resamples of ``values`` ``(n,)`` -> ``(n_resamples,)``."""
    n = values.shape[0]
    chunk = max(1, _BOOTSTRAP_CHUNK_ELEMENTS // n)
    out = []
    for start in range(0, n_resamples, chunk):
        size = min(chunk, n_resamples - start)
        resamples = values[rng.integers(0, n, size=(size, n))]         # (size, n)
        try:
            stats = np.asarray(statistic(resamples, axis=-1), dtype=float)
        except TypeError as exc:
            raise ValueError(
                f"statistic {statistic!r} must accept an axis= argument like np.mean ({exc})"
            ) from exc
        if stats.shape != (size,):
            raise ValueError(f"statistic(resamples (k, n), axis=-1) must return shape (k,), got {stats.shape}")
        out.append(stats)
    return np.concatenate(out)


def _check_bootstrap_values(values, name: str) -> np.ndarray:
    array = as_finite_array(values, name, ndim=1)
    if array.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 values to bootstrap, got {array.tolist()}")
    return array


def bootstrap_ci(values, statistic: Callable = np.mean, n_resamples: int = 10_000,
                 confidence: float = 0.95, seed: int = 0) -> dict:
    """Percentile bootstrap confidence interval of ``statistic(values)``.

    ============ ========= ===========================================================
    argument     shape     meaning
    ============ ========= ===========================================================
    values       ``(n,)``  e.g. one success rate per trained model, ``n >= 2``
    statistic    callable  a reduction accepting ``axis=`` (``np.mean``, ``np.median``)
    returns      dict      ``estimate`` (statistic of ``values``), ``ci_low``, ``ci_high``,
                           ``confidence``, ``n_resamples``
    ============ ========= ===========================================================

    ``n_resamples`` resamples of size ``n`` are drawn with replacement from a
    ``np.random.default_rng(seed)`` (vectorised), and the interval is the
    ``(1 - confidence)/2`` and ``(1 + confidence)/2`` quantiles of their statistics. With the
    five models per setting of the paper, the percentile interval is narrower than the true one
    (it cannot see variation beyond the five values): read it as a screen, not a guarantee.
    """
    array = _check_bootstrap_values(values, "values")
    confidence = _check_confidence(confidence)
    n_resamples = _check_n_resamples(n_resamples)
    rng = np.random.default_rng(seed)
    stats = _resampled_statistic(array, statistic, n_resamples, rng)
    low, high = np.quantile(stats, [(1 - confidence) / 2, (1 + confidence) / 2])
    return {
        "estimate": float(statistic(array)),
        "ci_low": float(low),
        "ci_high": float(high),
        "confidence": confidence,
        "n_resamples": n_resamples,
    }


def bootstrap_difference(a, b, n_resamples: int = 10_000, confidence: float = 0.95, seed: int = 0) -> dict:
    """Bootstrap the difference of means ``mean(a) - mean(b)`` of two methods' per-seed values.

    ========== ========= ==========================================================
    argument   shape     meaning
    ========== ========= ==========================================================
    a          ``(na,)`` per-seed values of method A, ``na >= 2``
    b          ``(nb,)`` per-seed values of method B, ``nb >= 2`` (need not equal na)
    returns    dict      ``mean_diff`` = mean(a) - mean(b) of the data; ``ci_low``,
                         ``ci_high``: percentile interval of the replicate differences;
                         ``prob_improvement``: fraction of replicates with
                         mean(a*) > mean(b*); ``confidence``; ``n_resamples``
    ========== ========= ==========================================================

    The two groups are resampled independently (different seeds train different models, so
    there is no pairing), both from one ``np.random.default_rng(seed)``.
    """
    a = _check_bootstrap_values(a, "a")
    b = _check_bootstrap_values(b, "b")
    confidence = _check_confidence(confidence)
    n_resamples = _check_n_resamples(n_resamples)
    rng = np.random.default_rng(seed)
    means_a = _resampled_statistic(a, np.mean, n_resamples, rng)
    means_b = _resampled_statistic(b, np.mean, n_resamples, rng)
    diffs = means_a - means_b
    low, high = np.quantile(diffs, [(1 - confidence) / 2, (1 + confidence) / 2])
    return {
        "mean_diff": float(a.mean() - b.mean()),
        "ci_low": float(low),
        "ci_high": float(high),
        "prob_improvement": float(np.mean(means_a > means_b)),
        "confidence": confidence,
        "n_resamples": n_resamples,
    }


def _claimed_region(direction: str, margin: float) -> tuple[float, bool, float, bool]:
    """The claimed set of differences as ``(low, low_closed, high, high_closed)``."""
    inf = float("inf")
    return {
        "greater": (margin, False, inf, False),            # a - b > margin
        "less": (-inf, False, -margin, False),             # a - b < -margin
        "equal_or_greater": (-margin, True, inf, False),   # a - b >= -margin
        "equal_or_less": (-inf, False, margin, True),      # a - b <= margin
        "equal": (-margin, True, margin, True),            # |a - b| <= margin
    }[direction]


def claim_verdict(diff_result: dict, direction: str = "greater", margin: float = 0.0) -> str:
    """Turn a confidence interval of ``a - b`` into a verdict on a claim about ``a`` versus ``b``.

    ``diff_result`` is what :func:`bootstrap_difference` returns (only ``ci_low`` and
    ``ci_high`` are read). ``margin >= 0`` is the tolerance, in the units of the values (e.g.
    percentage points), within which two methods count as equal. The claimed region of
    ``a - b`` is:

    ==================== ================================== =========================
    direction            claim                              region of ``a - b``
    ==================== ================================== =========================
    ``greater``          A beats B                          ``> margin``
    ``less``             A is below B                       ``< -margin``
    ``equal_or_greater`` A is on par with or better than B  ``>= -margin``
    ``equal_or_less``    A is on par with or below B        ``<= margin``
    ``equal``            A is on par with B                 ``[-margin, margin]``
    ==================== ================================== =========================

    Rules: the whole interval inside the region -> ``"reproduced"``; the whole interval outside
    it (on the other side) -> ``"not reproduced"``; an interval that straddles a boundary ->
    ``"inconclusive"``.
    """
    if direction not in CLAIM_DIRECTIONS:
        raise ValueError(f"direction must be one of {CLAIM_DIRECTIONS}, got {direction!r}")
    if not (isinstance(margin, (int, float)) and np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a finite number >= 0, got {margin!r}")
    if not isinstance(diff_result, dict) or "ci_low" not in diff_result or "ci_high" not in diff_result:
        raise ValueError(f"diff_result must be a dict with 'ci_low' and 'ci_high', got {diff_result!r}")
    ci_low, ci_high = float(diff_result["ci_low"]), float(diff_result["ci_high"])
    if not (np.isfinite(ci_low) and np.isfinite(ci_high)) or ci_low > ci_high:
        raise ValueError(f"interval [{ci_low}, {ci_high}] is not a finite interval with low <= high")
    low, low_closed, high, high_closed = _claimed_region(direction, float(margin))

    def inside(value: float) -> bool:
        above = value >= low if low_closed else value > low
        below = value <= high if high_closed else value < high
        return above and below

    if inside(ci_low) and inside(ci_high):       # the region is an interval: both ends in -> all in
        return "reproduced"
    entirely_below = ci_high < low if low_closed else ci_high <= low
    entirely_above = ci_low > high if high_closed else ci_low >= high
    if entirely_below or entirely_above:
        return "not reproduced"
    return "inconclusive"
