"""The verdict vocabulary and the claim rule: when a comparison, and a claim of several, holds.

* :func:`claim_verdict`, :func:`claim_gap`, :func:`powered_verdict` -- one comparison: its
  interval of ``a - b`` read as "reproduced" / "not reproduced" / "inconclusive", and
  "underpowered" where the paper's own gap is smaller than our seeds can detect.
* :func:`one_sided_p_values`, :func:`holm_reject`, :func:`decide_claims` -- a claim of ``k``
  comparisons: **reproduced** when every comparison holds at one-sided level :data:`LEVEL`
  (an intersection-union test: its chance of a false "reproduced" is at most :data:`LEVEL`
  whatever the dependence); **not reproduced** when Holm's step-down procedure over the
  one-sided p-values against the claim rejects at least one comparison at family-wise level
  :data:`LEVEL`; else **not resolved**. :data:`LEVEL` = 0.025 one-sided is the two-sided 95 %
  interval the report prints, so a one-comparison claim reads exactly off its interval.
* :func:`least_favourable_means`, :func:`simulate_claim`, :func:`operating_characteristics` --
  the rule's measured error rates on simulated seeds (normal per-seed values with our per-cell
  stds), seeded and vectorised.

Every test uses the interval of :func:`latentpi_lite.core.intervals.welch_arrays` (its
``se`` and ``df``), the one the report prints.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.stats

from latentpi_lite.core import statistics
from latentpi_lite.core import intervals

VERDICTS = ("reproduced", "not reproduced", "inconclusive")
"""What one comparison's interval says (:func:`claim_verdict`)."""
UNDERPOWERED = "underpowered"
CLAIM_DIRECTIONS = ("greater", "less", "equal_or_greater", "equal_or_less", "equal")
NOT_RESOLVED = "not resolved"
CLAIM_VERDICTS = ("reproduced", "not reproduced", NOT_RESOLVED)
"""What a claim of several comparisons can be (:func:`decide_claims`)."""
LEVEL = 0.025
"""One-sided level of every test of the claim rule (= the two-sided 95 % intervals)."""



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


def _check_claim(direction: str, margin: float) -> float:
    if direction not in CLAIM_DIRECTIONS:
        raise ValueError(f"direction must be one of {CLAIM_DIRECTIONS}, got {direction!r}")
    if isinstance(margin, bool) or not (isinstance(margin, (int, float)) and np.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a finite number >= 0, got {margin!r}")
    return float(margin)


def claim_verdict(diff_result: dict, direction: str = "greater", margin: float = 0.0) -> str:
    """Turn a confidence interval of ``a - b`` into a verdict on a claim about ``a`` versus ``b``.

    ``diff_result`` is what :func:`latentpi_lite.core.intervals.welch_difference` (or
    ``bootstrap_difference``) returns (only ``ci_low`` and ``ci_high`` are read). ``margin >= 0``
    is the tolerance, in the units of the values (e.g.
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
    margin = _check_claim(direction, margin)
    if not isinstance(diff_result, dict) or "ci_low" not in diff_result or "ci_high" not in diff_result:
        raise ValueError(f"diff_result must be a dict with 'ci_low' and 'ci_high', got {diff_result!r}")
    ci_low, ci_high = float(diff_result["ci_low"]), float(diff_result["ci_high"])
    if not (np.isfinite(ci_low) and np.isfinite(ci_high)) or ci_low > ci_high:
        raise ValueError(f"interval [{ci_low}, {ci_high}] is not a finite interval with low <= high")
    low, low_closed, high, high_closed = _claimed_region(direction, margin)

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


def claim_gap(claimed_difference: float, direction: str = "greater", margin: float = 0.0) -> float:
    """How far a difference ``a - b`` (e.g. the paper's own) lies inside the claimed region, to its nearest boundary.

    ``greater``: ``d - margin``; ``less``: ``-margin - d``; ``equal_or_greater``: ``d + margin``;
    ``equal_or_less``: ``margin - d``; ``equal``: ``margin - |d|``. Positive: inside, and the
    size of the true effect a test of the claim has to detect; zero or negative: the difference
    does not support the claim.
    """
    margin = _check_claim(direction, margin)
    if not (isinstance(claimed_difference, (int, float, np.floating)) and np.isfinite(claimed_difference)):
        raise ValueError(f"claimed_difference must be a finite number, got {claimed_difference!r}")
    d = float(claimed_difference)
    return {"greater": d - margin, "less": -margin - d, "equal_or_greater": d + margin,
            "equal_or_less": margin - d, "equal": margin - abs(d)}[direction]


def powered_verdict(interval_verdict: str, gap: float | None, detectable: float) -> str:
    """``"underpowered"`` where a claim the interval did not confirm has a gap below what the seeds detect.

    ``interval_verdict``: :func:`claim_verdict`'s; ``gap``: :func:`claim_gap` of the paper's own
    difference (None where the paper gives no number); ``detectable``:
    :func:`detectable_difference` of our seeds. Only an inconclusive interval can become
    underpowered: a reproduced one stays reproduced (the seeds did resolve it), and a "not
    reproduced" one stays so (its interval lies wholly on the wrong side: our seeds detected a
    difference against the claim, whatever the paper's gap). So does every verdict where ``gap``
    is None or <= 0 (the paper's own means do not support the claim there, so no number of seeds
    would).
    """
    if interval_verdict not in VERDICTS:
        raise ValueError(f"interval_verdict must be one of {VERDICTS}, got {interval_verdict!r}")
    if not (isinstance(detectable, (int, float, np.floating)) and detectable >= 0):
        raise ValueError(f"detectable must be a number >= 0, got {detectable!r}")
    if interval_verdict != "inconclusive" or gap is None or not np.isfinite(gap) or gap <= 0:
        return interval_verdict
    return UNDERPOWERED if gap < detectable else interval_verdict


# --------------------------------------------------------------------------- the claim rule

def _t_cdf_sf(z, df) -> tuple[np.ndarray, np.ndarray]:
    return scipy.stats.t.cdf(z, df), scipy.stats.t.sf(z, df)


def _standardised(mean_diff, se, shift: float) -> np.ndarray:
    """``(mean_diff - shift) / se``; +-inf where ``se`` is 0 (0 where the difference is also 0)."""
    d, se = np.asarray(mean_diff, dtype=float) - shift, np.asarray(se, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(se > 0, d / np.where(se > 0, se, 1.0), np.where(d == 0, 0.0, np.sign(d) * np.inf))


def one_sided_p_values(mean_diff, se, df, direction: str, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(p_holds, p_contradicts)`` of a claim about ``a - b``, from a t statistic; arrays broadcast.

    ``p_holds`` tests "the claim is false" (small: the claim holds); ``p_contradicts`` tests "the
    claim is true" at the boundary of its region (small: it is contradicted). With ``q`` the
    ``1 - p`` quantile of t(df), ``p_holds <= p`` exactly when the two-sided ``1 - 2p`` interval
    lies in the claimed region (:func:`claim_verdict`), ``p_contradicts <= p`` when it lies wholly
    outside. ``equal`` takes the larger of its two one-sided p-values for "holds" (TOST) and the
    smaller for "contradicts". Entries with ``se`` or ``df`` not finite (fewer than 2 seeds) get 1 and 1.
    """
    margin = _check_claim(direction, margin)
    df = np.asarray(df, dtype=float)
    cdf_hi, sf_hi = _t_cdf_sf(_standardised(mean_diff, se, margin), df)      # against a - b = +margin
    cdf_lo, sf_lo = _t_cdf_sf(_standardised(mean_diff, se, -margin), df)     # against a - b = -margin
    holds, contradicts = {
        "greater": (sf_hi, cdf_hi),                 # region a - b > margin
        "equal_or_less": (cdf_hi, sf_hi),           # a - b <= margin
        "less": (cdf_lo, sf_lo),                    # a - b < -margin
        "equal_or_greater": (sf_lo, cdf_lo),        # a - b >= -margin
        "equal": (np.maximum(sf_lo, cdf_hi), np.minimum(cdf_lo, sf_hi)),
    }[direction]
    valid = np.isfinite(np.asarray(se, dtype=float)) & np.isfinite(df)
    return np.where(valid, holds, 1.0), np.where(valid, contradicts, 1.0)


def holm_reject(p_values, level: float = LEVEL) -> np.ndarray:
    """Holm's step-down rejections of ``p_values (..., k)`` at family-wise ``level``, vectorised:
    the i-th smallest p is rejected when it and every smaller one satisfy ``p_(j) <= level / (k - j + 1)``."""
    p = np.asarray(p_values, dtype=float)
    k = p.shape[-1]
    order = np.argsort(p, axis=-1)
    sorted_p = np.take_along_axis(p, order, axis=-1)
    passes = sorted_p <= level / (k - np.arange(k))
    keep = np.cumprod(passes, axis=-1).astype(bool)
    rejected = np.zeros_like(keep)
    np.put_along_axis(rejected, order, keep, axis=-1)
    return rejected


def decide_claims(p_holds, p_contradicts, level: float = LEVEL, holm: bool = True) -> np.ndarray:
    """The claim rule on ``(..., k)`` p-values of a claim's ``k`` comparisons -> ``(...)`` indices
    into :data:`CLAIM_VERDICTS`: 0 reproduced (every ``p_holds <= level``), 1 not reproduced
    (:func:`holm_reject` of ``p_contradicts`` rejects one), else 2 not resolved. Both cannot happen
    together for ``level < 0.5``. ``holm=False``: any ``p_contradicts <= level`` contradicts (no
    multiplicity control: the old rule, kept to measure what the correction buys)."""
    p_holds, p_contradicts = np.asarray(p_holds, dtype=float), np.asarray(p_contradicts, dtype=float)
    reproduced = np.all(p_holds <= level, axis=-1)
    contradicted = np.any(holm_reject(p_contradicts, level) if holm else p_contradicts <= level, axis=-1)
    return np.where(reproduced, 0, np.where(contradicted, 1, 2))


def size_p_values(mean_diff, se, df, paper_diff) -> np.ndarray:
    """Two-sided p-values of "the true ``a - b`` is the paper's ``paper_diff``" (small: our seeds
    exclude the paper's size); 1 where ``se`` or ``df`` is not finite."""
    z = np.abs(_standardised(np.asarray(mean_diff, dtype=float) - paper_diff, se, 0.0))
    valid = np.isfinite(np.asarray(se, dtype=float)) & np.isfinite(np.asarray(df, dtype=float))
    return np.where(valid, np.minimum(1.0, 2 * scipy.stats.t.sf(z, np.asarray(df, dtype=float))), 1.0)


# --------------------------------------------------------------------------- operating characteristics

@dataclass(frozen=True)
class SimulatedComparison:
    """One comparison of a simulated claim: cells ``a`` and ``b`` (indices into the claim's cells)."""

    a: int
    b: int
    direction: str
    margin: float = 0.0


def boundary_difference(direction: str, margin: float) -> float:
    """The ``a - b`` on the edge of the claimed region nearest "the claim is false": ``margin``
    (greater, equal_or_less, equal) or ``-margin`` (less, equal_or_greater); 0 for a strict claim."""
    margin = _check_claim(direction, margin)
    return margin if direction in ("greater", "equal_or_less", "equal") else -margin


def least_favourable_means(n_cells: int, comparisons: Sequence[SimulatedComparison]) -> np.ndarray:
    """``(n_cells,)`` true means putting every comparison on its :func:`boundary_difference`: all
    methods equal where the claim is strict ("A beats B": a tie), an on-par comparison on the edge
    of its band. ValueError where the comparisons admit no such means."""
    means = np.zeros(n_cells)
    for c in comparisons:
        shift = boundary_difference(c.direction, c.margin)
        if shift:
            means[c.a] = means[c.b] + shift
    for c in comparisons:
        if not np.isclose(means[c.a] - means[c.b], boundary_difference(c.direction, c.margin)):
            raise ValueError(f"no means put every comparison on its boundary (cells {c.a}, {c.b})")
    return means


def simulate_claim(means, stds, n_seeds: Sequence[int], comparisons: Sequence[SimulatedComparison],
                   n_episodes: Sequence[int | None] | None = None, n_repeats: int = 4000, seed: int = 0,
                   level: float = LEVEL, holm: bool = True) -> np.ndarray:
    """Shares ``(3,)`` of simulated experiments the claim rule calls each of :data:`CLAIM_VERDICTS`.

    ``means (K,)``, ``stds (K,)``: each cell's true mean and seed std (a cell is one set of trained
    models, shared by every comparison that reads it); ``n_seeds (K,)``; ``n_episodes (K,)``:
    the binomial floor of each cell's interval (None: none), as the verdicts use it. Per-seed
    values are normal; ``n_repeats`` experiments from ``np.random.default_rng(seed)``.
    """
    means, stds = np.asarray(means, dtype=float), np.asarray(stds, dtype=float)
    n_episodes = [None] * len(means) if n_episodes is None else list(n_episodes)
    rng = np.random.default_rng(seed)
    cells = [means[k] + stds[k] * rng.standard_normal((n_repeats, int(n_seeds[k]))) for k in range(len(means))]
    p_holds, p_contradicts = [], []
    for c in comparisons:
        floor = n_episodes[c.a] if n_episodes[c.a] == n_episodes[c.b] else None
        diff, se, df = intervals.welch_arrays(cells[c.a], cells[c.b], floor)
        holds, contradicts = one_sided_p_values(diff, se, df, c.direction, c.margin)
        p_holds.append(holds)
        p_contradicts.append(contradicts)
    decisions = decide_claims(np.stack(p_holds, axis=-1), np.stack(p_contradicts, axis=-1), level, holm)
    return np.bincount(decisions, minlength=3) / n_repeats


def operating_characteristics(paper_means, stds, n_seeds: Sequence[int],
                              comparisons: Sequence[SimulatedComparison],
                              n_episodes: Sequence[int | None] | None = None, n_repeats: int = 4000,
                              seed: int = 0, level: float = LEVEL, holm: bool = True) -> dict[str, float]:
    """The claim rule's error rates with our seed spreads (:func:`simulate_claim`):

    * ``false_reproduced_rate_if_equal``: share "reproduced" when all methods are equal (on-par
      comparisons on the edge of their band: :func:`least_favourable_means`);
    * ``false_not_reproduced_rate_if_paper_true``: share "not reproduced" when the paper's means
      ``(K,)`` are the true ones;
    * ``power_if_paper_true``: share "reproduced" then.
    """
    null = simulate_claim(least_favourable_means(len(stds), comparisons), stds, n_seeds, comparisons,
                          n_episodes, n_repeats, seed, level, holm)
    paper = simulate_claim(paper_means, stds, n_seeds, comparisons, n_episodes, n_repeats, seed + 1, level, holm)
    return {"false_reproduced_rate_if_equal": float(null[0]),
            "false_not_reproduced_rate_if_paper_true": float(paper[1]),
            "power_if_paper_true": float(paper[0])}
