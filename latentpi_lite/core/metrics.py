"""The paper's metrics and the statistics used to compare methods across seeds.

* :func:`success_rate` -- percent of successful episodes (Table I).
* :func:`robustness_auc` -- normalised area under the success-vs-noise curve (Table II).
* :func:`gaussian_frechet_distance`, :func:`frechet_distance_from_stats`,
  :func:`frechet_distance_per_step` -- the Gaussian (FID-style) Frechet distance between two sets of
  latent states, per time step for Fig. 2.
* :func:`mean_std`, :func:`format_mean_std` -- the tables' "mean +- std" over trained models.
* :func:`bootstrap_ci`, :func:`bootstrap_difference`, :func:`claim_verdict` -- percentile bootstrap
  intervals and the rule that turns one into "reproduced" / "not reproduced" / "inconclusive".

Every function checks its input where it enters and raises ``ValueError`` naming the offending
value or shape.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.linalg

VERDICTS = ("reproduced", "not reproduced", "inconclusive")
CLAIM_DIRECTIONS = ("greater", "less", "equal_or_greater", "equal_or_less", "equal")

# Bootstrap resamples are drawn in chunks of at most this many indices, so 10_000 resamples of a
# large sample do not allocate one huge index array.
_BOOTSTRAP_CHUNK_ELEMENTS = 4_000_000


# --------------------------------------------------------------------------- input checks


def _as_finite_array(values, name: str, ndim: int | None = None) -> np.ndarray:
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


# --------------------------------------------------------------------------- task metrics


def success_rate(outcomes, axis: int | None = None):
    """Percent of successful episodes.

    ========= =========== ===================================================================
    argument  shape       meaning
    ========= =========== ===================================================================
    outcomes  any         one entry per episode: bool, or numbers that are exactly 0 or 1
    axis      int or None the episode axis; ``None`` pools every entry
    returns   float / arr ``100 * mean(outcomes)`` in percent, ``[0, 100]``
    ========= =========== ===================================================================
    """
    array = np.asarray(outcomes)
    if array.size == 0:
        raise ValueError(f"outcomes is empty (shape {array.shape}): no episodes to rate")
    if array.dtype != bool:
        if not np.issubdtype(array.dtype, np.number):
            raise ValueError(f"outcomes must be bool or 0/1 numbers, got dtype {array.dtype}")
        not_binary = ~np.isin(array, (0, 1))
        if np.any(not_binary):
            bad = np.argwhere(not_binary)[0]
            raise ValueError(
                f"outcomes must be bool or exactly 0/1, got {array[tuple(bad)]!r} at index {tuple(bad)}"
            )
    if axis is not None and not -array.ndim <= axis < array.ndim:
        raise ValueError(f"axis {axis} out of range for outcomes of shape {array.shape}")
    rate = 100.0 * np.mean(array.astype(float), axis=axis)
    return float(rate) if np.ndim(rate) == 0 else rate


def robustness_auc(noise_levels, success_rates_percent):
    """Normalised area under the success-rate-vs-noise curve, in percent (Table II).

    ===================== ============= =========================================================
    argument              shape         meaning
    ===================== ============= =========================================================
    noise_levels          ``(L,)``      the noise grid, ``L >= 2``, strictly increasing, finite
    success_rates_percent ``(..., L)``  success rate in percent at each level (leading axes:
                                        e.g. one row per trained model)
    returns               ``()``/``(...)`` ``trapezoid(rates, levels) / (levels[-1] - levels[0])``
    ===================== ============= =========================================================

    The trapezoid area is divided by the grid span and by 100 % to get a fraction of the ideal
    area (100 % success at every level), and that fraction is reported in percent. So the result
    lies in ``[0, 100]``, equals the success rate when the curve is flat, and does not depend on
    the units of the noise axis -- only on where the grid starts and ends, which the caller picks.
    """
    levels = _as_finite_array(noise_levels, "noise_levels", ndim=1)
    if levels.shape[0] < 2:
        raise ValueError(f"noise_levels needs at least 2 levels, got {levels.tolist()}")
    steps = np.diff(levels)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ValueError(
            f"noise_levels must be strictly increasing: "
            f"levels[{i}]={levels[i]!r} >= levels[{i + 1}]={levels[i + 1]!r}"
        )
    rates = _as_finite_array(success_rates_percent, "success_rates_percent")
    if rates.shape[-1] != levels.shape[0]:
        raise ValueError(
            f"success_rates_percent has shape {rates.shape}; its last axis must match the "
            f"{levels.shape[0]} noise levels"
        )
    if np.any((rates < 0) | (rates > 100)):
        bad = rates[(rates < 0) | (rates > 100)][0]
        raise ValueError(f"success rates must be percentages in [0, 100], got {bad!r}")
    area = np.trapezoid(rates, levels, axis=-1)
    auc = area / (levels[-1] - levels[0])
    return float(auc) if np.ndim(auc) == 0 else auc


# --------------------------------------------------------------------------- Frechet distance


def _check_stats(mu, cov, name: str) -> tuple[np.ndarray, np.ndarray]:
    mu = _as_finite_array(mu, f"{name} mean", ndim=1)
    cov = _as_finite_array(cov, f"{name} covariance", ndim=2)
    d = mu.shape[0]
    if cov.shape != (d, d):
        raise ValueError(
            f"{name} covariance has shape {cov.shape}, expected ({d}, {d}) for a mean of shape {mu.shape}"
        )
    scale = max(1.0, float(np.max(np.abs(cov))))
    if not np.allclose(cov, cov.T, rtol=0.0, atol=1e-8 * scale):
        raise ValueError(f"{name} covariance is not symmetric (max |C - C^T| = {np.max(np.abs(cov - cov.T)):.3g})")
    min_eig = float(np.linalg.eigvalsh(cov).min())
    if min_eig < -1e-8 * scale:
        raise ValueError(f"{name} covariance is not positive semi-definite (smallest eigenvalue {min_eig:.3g})")
    return mu, cov


def _sqrt_psd_eigvals(eigvals: np.ndarray) -> np.ndarray:
    """``sqrt`` of PSD eigenvalues ``(..., d)``, with round-off ones set to 0 first.

    Eigenvalues below the usual rank tolerance ``d * eps * max|eigval|`` are round-off of a true
    zero (a singular covariance); left alone, ``sqrt`` would turn ``1e-16`` into ``1e-8``.
    """
    tolerance = eigvals.shape[-1] * np.finfo(float).eps * np.max(np.abs(eigvals), axis=-1, keepdims=True)
    return np.sqrt(np.where(eigvals > tolerance, eigvals, 0.0))


def _psd_sqrt(cov: np.ndarray) -> np.ndarray:
    """Symmetric square root of a batch of PSD matrices ``(..., d, d)``."""
    eigvals, eigvecs = np.linalg.eigh(cov)
    root = _sqrt_psd_eigvals(eigvals)
    return (eigvecs * root[..., None, :]) @ np.swapaxes(eigvecs, -1, -2)


def _trace_sqrt_product_eigh(cov1: np.ndarray, cov2: np.ndarray) -> np.ndarray:
    """``Tr((C1 C2)^{1/2})`` for batches ``(..., d, d)``, via ``Tr((S C2 S)^{1/2})``, ``S = C1^{1/2}``.

    ``C1 C2`` and ``S C2 S`` have the same eigenvalues, and ``S C2 S`` is symmetric PSD, so its
    eigenvalues are real and non-negative (round-off ones are set to 0): no complex arithmetic and no
    trouble with singular covariances.
    """
    root1 = _psd_sqrt(cov1)
    middle = root1 @ cov2 @ root1
    middle = 0.5 * (middle + np.swapaxes(middle, -1, -2))
    return _sqrt_psd_eigvals(np.linalg.eigvalsh(middle)).sum(axis=-1)


def _trace_sqrt_product_sqrtm(cov1: np.ndarray, cov2: np.ndarray, eps: float = 1e-6) -> float:
    """``Tr((C1 C2)^{1/2})`` as the FID reference implementation computes it (one pair ``(d, d)``).

    ``scipy.linalg.sqrtm`` of the product; if that is not finite, ``eps`` is added to both
    diagonals and it is tried again; an imaginary part from round-off is dropped, a large one
    (``> 1e-3`` on the diagonal) is an error.
    """
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", scipy.linalg.LinAlgWarning)  # singular products are expected
        covmean = scipy.linalg.sqrtm(cov1 @ cov2)
        if not np.all(np.isfinite(covmean)):
            offset = np.eye(cov1.shape[0]) * eps
            covmean = scipy.linalg.sqrtm((cov1 + offset) @ (cov2 + offset))
    if np.iscomplexobj(covmean):
        max_imag = float(np.max(np.abs(np.diagonal(covmean).imag)))
        if max_imag > 1e-3:
            raise ValueError(f"sqrtm(C1 C2) has an imaginary diagonal component of {max_imag:.3g}")
        covmean = covmean.real
    return float(np.trace(covmean))


def _frechet_from_checked_stats(mu1, cov1, mu2, cov2, squared: bool, method: str):
    """Batched core: ``mu (..., d)``, ``cov (..., d, d)`` -> ``(...)``."""
    diff = mu1 - mu2
    if method == "eigh":
        trace_sqrt = _trace_sqrt_product_eigh(cov1, cov2)
    else:
        flat1 = cov1.reshape(-1, *cov1.shape[-2:])
        flat2 = cov2.reshape(-1, *cov2.shape[-2:])
        trace_sqrt = np.array([_trace_sqrt_product_sqrtm(a, b) for a, b in zip(flat1, flat2)])
        trace_sqrt = trace_sqrt.reshape(cov1.shape[:-2])
    distance_sq = (
        np.sum(diff * diff, axis=-1)
        + np.trace(cov1, axis1=-2, axis2=-1)
        + np.trace(cov2, axis1=-2, axis2=-1)
        - 2.0 * trace_sqrt
    )
    distance_sq = np.clip(distance_sq, 0.0, None)  # round-off can dip just below zero
    return distance_sq if squared else np.sqrt(distance_sq)


def _check_method(method: str) -> str:
    if method not in ("eigh", "sqrtm"):
        raise ValueError(f"method must be 'eigh' or 'sqrtm', got {method!r}")
    return method


def frechet_distance_from_stats(mu1, cov1, mu2, cov2, squared: bool = True, method: str = "eigh") -> float:
    """Frechet distance between the Gaussians ``N(mu1, cov1)`` and ``N(mu2, cov2)``.

    ======== ========== ========================================
    argument shape      meaning
    ======== ========== ========================================
    mu1, mu2 ``(d,)``   means
    cov1/2   ``(d, d)`` covariances (symmetric PSD; may be singular)
    returns  float      see ``squared``
    ======== ========== ========================================

    With ``squared=True`` (the default, the number FID reports) it returns
    ``||mu1 - mu2||^2 + Tr(cov1 + cov2 - 2 (cov1 cov2)^{1/2})``, the **squared** 2-Wasserstein
    distance between the two Gaussians; ``squared=False`` returns its square root, the distance
    itself (a metric). The result is clipped at 0 against round-off.

    ``method="eigh"`` (default) computes the trace term as ``Tr((S cov2 S)^{1/2})`` with
    ``S = cov1^{1/2}`` from symmetric eigen-decompositions: exact for singular covariances (fewer
    samples than dimensions) and needing no jitter. ``method="sqrtm"`` reproduces the FID
    reference implementation (``scipy.linalg.sqrtm`` of ``cov1 @ cov2``, ``1e-6`` diagonal jitter
    if that is not finite, round-off imaginary part dropped), for comparison with published FIDs.
    """
    mu1, cov1 = _check_stats(mu1, cov1, "first")
    mu2, cov2 = _check_stats(mu2, cov2, "second")
    if mu1.shape != mu2.shape:
        raise ValueError(f"the two Gaussians have different dimensions: {mu1.shape[0]} and {mu2.shape[0]}")
    return float(_frechet_from_checked_stats(mu1, cov1, mu2, cov2, squared, _check_method(method)))


def _check_samples(samples, name: str) -> np.ndarray:
    array = _as_finite_array(samples, name)
    if array.ndim != 2:
        raise ValueError(f"{name} must have shape (n, d), got {array.shape} (use x.reshape(-1, 1) for 1-D data)")
    if array.shape[0] < 2:
        raise ValueError(f"{name} needs at least 2 samples to estimate a covariance, got shape {array.shape}")
    return array


def gaussian_frechet_distance(x, y, squared: bool = True, method: str = "eigh") -> float:
    """Frechet distance between Gaussians fitted to two sample sets.

    ======== ============ ===================================================
    argument shape        meaning
    ======== ============ ===================================================
    x        ``(n1, d)``  samples of the first distribution, ``n1 >= 2``
    y        ``(n2, d)``  samples of the second, ``n2 >= 2``
    returns  float        squared distance by default, see :func:`frechet_distance_from_stats`
    ======== ============ ===================================================

    Each set is summarised by its sample mean and its unbiased sample covariance (``ddof=1``, as
    ``np.cov`` and the FID reference do).
    """
    x = _check_samples(x, "x")
    y = _check_samples(y, "y")
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x has {x.shape[1]} dimensions and y has {y.shape[1]}: shapes {x.shape} and {y.shape}")
    mu1, cov1 = x.mean(axis=0), np.atleast_2d(np.cov(x, rowvar=False))
    mu2, cov2 = y.mean(axis=0), np.atleast_2d(np.cov(y, rowvar=False))
    return float(_frechet_from_checked_stats(mu1, cov1, mu2, cov2, squared, _check_method(method)))


def _masked_stats_per_step(samples: np.ndarray, mask: np.ndarray):
    """Per-step mean ``(T, d)``, covariance ``(T, d, d)`` (``ddof=1``) and count ``(T,)`` of valid entries."""
    weights = mask[..., None].astype(float)                          # (n, T, 1)
    count = mask.sum(axis=0)                                         # (T,)
    safe = np.where(mask[..., None], samples, 0.0)                   # padding may hold anything
    mean = safe.sum(axis=0) / np.maximum(count, 1)[:, None]          # (T, d)
    centred = (safe - mean[None]) * weights                          # (n, T, d), padding -> 0
    cov = np.einsum("ntd,nte->tde", centred, centred) / np.maximum(count - 1, 1)[:, None, None]
    return mean, cov, count


def _check_sequences(samples, mask, name: str) -> tuple[np.ndarray, np.ndarray]:
    array = np.asarray(samples, dtype=float)
    if array.ndim != 3 or array.shape[0] == 0 or array.shape[1] == 0 or array.shape[2] == 0:
        raise ValueError(f"{name} must have shape (n, T, d) with n, T, d >= 1, got {array.shape}")
    if mask is None:
        mask = np.ones(array.shape[:2], dtype=bool)
    else:
        mask = np.asarray(mask)
        if mask.dtype != bool:
            raise ValueError(f"{name}_mask must be a bool array (True = valid step), got dtype {mask.dtype}")
        if mask.shape != array.shape[:2]:
            raise ValueError(
                f"{name}_mask has shape {mask.shape}, expected {array.shape[:2]} for {name} of shape {array.shape}"
            )
    valid_values = array[mask]                                        # (n_valid, d)
    if not np.all(np.isfinite(valid_values)):
        n, t = np.argwhere(mask & ~np.all(np.isfinite(array), axis=-1))[0]
        raise ValueError(f"{name} has a non-finite value at a valid (unmasked) step: sample {n}, step {t}")
    return array, mask


def frechet_distance_per_step(x, y, x_mask=None, y_mask=None, squared: bool = True,
                              method: str = "eigh", min_samples: int = 2) -> np.ndarray:
    """Frechet distance between two sets of sequences, one value per time step (Fig. 2).

    ============== ============== =====================================================
    argument       shape          meaning
    ============== ============== =====================================================
    x              ``(n1, T, d)`` e.g. latent states of generated trajectories
    y              ``(n2, T, d)`` e.g. latent states of training trajectories
    x_mask, y_mask ``(n, T)``     bool, True where a step is real (not padding);
                                  ``None`` means every step is real
    returns        ``(T,)``       the distance at each step; ``NaN`` where either set has
                                  fewer than ``min_samples`` valid sequences
    ============== ============== =====================================================

    At step ``t`` each set is summarised by the mean and unbiased covariance (``ddof=1``) of its
    valid entries, then :func:`frechet_distance_from_stats` is applied (batched over steps,
    squared by default). Padded entries are ignored whatever they hold (NaN padding is fine).
    Sequences of different lengths must first be padded (or cut) to a common ``T``.
    """
    if isinstance(min_samples, bool) or not isinstance(min_samples, (int, np.integer)) or min_samples < 2:
        raise ValueError(f"min_samples must be an int >= 2 (a covariance needs 2 samples), got {min_samples!r}")
    method = _check_method(method)
    x, x_mask = _check_sequences(x, x_mask, "x")
    y, y_mask = _check_sequences(y, y_mask, "y")
    if x.shape[1:] != y.shape[1:]:
        raise ValueError(f"x (n1, T, d) = {x.shape} and y (n2, T, d) = {y.shape} must share T and d")
    mu1, cov1, count1 = _masked_stats_per_step(x, x_mask)
    mu2, cov2, count2 = _masked_stats_per_step(y, y_mask)
    enough = (count1 >= min_samples) & (count2 >= min_samples)
    distance = np.full(x.shape[1], np.nan)
    if np.any(enough):
        distance[enough] = _frechet_from_checked_stats(
            mu1[enough], cov1[enough], mu2[enough], cov2[enough], squared, method
        )
    return distance


# --------------------------------------------------------------------------- over seeds


def mean_std(values) -> tuple[float, float]:
    """``(mean, sample std)`` of per-model values, for the tables' "mean +- std".

    The std is the sample standard deviation (``ddof=1``), the usual choice when the values are a
    few trained models drawn from the training procedure. With a single value it is undefined and
    returned as ``nan`` (the quick profile may train one model).
    """
    array = _as_finite_array(values, "values", ndim=1)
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
    array = _as_finite_array(values, name, ndim=1)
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
