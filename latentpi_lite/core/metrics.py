"""The paper's metrics: success rate, robustness AUC, Gaussian Frechet distance.

* :func:`success_rate` -- percent of successful episodes (Table I).
* :func:`robustness_auc` -- normalised area under the success-vs-noise curve (Table II).
* :func:`gaussian_frechet_distance`, :func:`frechet_distance_from_stats`,
  :func:`frechet_distance_per_step` -- the Gaussian (FID-style) Frechet distance between two sets of
  latent states, per time step for Fig. 2.

The statistics across seeds (mean +- std, bootstrap intervals, claim verdicts) live in
:mod:`latentpi_lite.core.statistics`.

Every function checks its input where it enters and raises ``ValueError`` naming the offending
value or shape.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from latentpi_lite.core.statistics import as_finite_array
from latentpi_lite import validate

__all__ = ["success_rate", "robustness_auc", "frechet_distance_from_stats", "gaussian_frechet_distance",
           "frechet_distance_per_step"]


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
    levels = as_finite_array(noise_levels, "noise_levels", ndim=1)
    if levels.shape[0] < 2:
        raise ValueError(f"noise_levels needs at least 2 levels, got {levels.tolist()}")
    steps = np.diff(levels)
    if np.any(steps <= 0):
        i = int(np.argmax(steps <= 0))
        raise ValueError(
            f"noise_levels must be strictly increasing: "
            f"levels[{i}]={levels[i]!r} >= levels[{i + 1}]={levels[i + 1]!r}"
        )
    rates = as_finite_array(success_rates_percent, "success_rates_percent")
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
    mu = as_finite_array(mu, f"{name} mean", ndim=1)
    cov = as_finite_array(cov, f"{name} covariance", ndim=2)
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
    array = as_finite_array(samples, name)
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
    if not validate.is_int(min_samples) or min_samples < 2:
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
