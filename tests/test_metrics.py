"""Metrics against closed forms, brute-force loops and the FID reference formula."""

import numpy as np
import pytest
import scipy.linalg

from latentpi_lite.core import metrics, statistics
from latentpi_lite.experiments import claim_rule


def random_spd(rng, d, rank=None):
    """A random symmetric PSD matrix (d, d) of the given rank (full by default)."""
    factor = rng.normal(size=(d, rank or d))
    return factor @ factor.T / d


def fid_reference(mu1, cov1, mu2, cov2):
    """The FID reference formula written out independently (scipy sqrtm of the product)."""
    covmean = scipy.linalg.sqrtm(cov1 @ cov2)
    return float(np.sum((mu1 - mu2) ** 2) + np.trace(cov1) + np.trace(cov2) - 2 * np.trace(covmean).real)


# --------------------------------------------------------------------------- success rate, AUC


def test_success_rate_counts_percent():
    assert metrics.success_rate([True, False, True, True]) == 75.0
    assert metrics.success_rate(np.array([1, 0, 0, 0, 1])) == 40.0
    per_model = metrics.success_rate(np.array([[1, 1, 0, 0], [1, 1, 1, 0]], dtype=bool), axis=1)
    np.testing.assert_allclose(per_model, [50.0, 75.0])


@pytest.mark.parametrize("bad, match", [
    ([], "empty"), ([0, 2, 1], "exactly 0/1"), ([1.0, np.nan], "nan"), (["yes"], "dtype"),
])
def test_success_rate_rejects_bad_outcomes(bad, match):
    with pytest.raises(ValueError, match=match):
        metrics.success_rate(bad)


def test_robustness_auc_closed_forms():
    levels = np.array([0.0, 0.01, 0.02, 0.05, 0.1])
    assert metrics.robustness_auc(levels, np.full(5, 73.0)) == pytest.approx(73.0)  # flat -> the rate
    linear = 100.0 * (1 - levels / levels[-1])                                          # 100 % -> 0 %
    assert metrics.robustness_auc(levels, linear) == pytest.approx(50.0)
    # Independent of the noise axis' units and origin.
    rates = np.array([90.0, 85.0, 70.0, 40.0, 10.0])
    assert metrics.robustness_auc(levels * 1000 + 3, rates) == pytest.approx(metrics.robustness_auc(levels, rates))


def test_robustness_auc_matches_a_trapezoid_loop_and_batches():
    rng = np.random.default_rng(3)
    levels = np.cumsum(rng.uniform(0.01, 0.2, size=7))
    rates = rng.uniform(0, 100, size=(4, 7))
    brute = []
    for row in rates:
        area = sum((levels[i + 1] - levels[i]) * (row[i] + row[i + 1]) / 2 for i in range(6))
        brute.append(area / (levels[-1] - levels[0]))
    np.testing.assert_allclose(metrics.robustness_auc(levels, rates), brute, rtol=1e-12)
    assert metrics.robustness_auc(levels, rates[1]) == pytest.approx(brute[1])


@pytest.mark.parametrize("levels, rates, match", [
    ([0.0], [50.0], "at least 2"),
    ([0.0, 0.1, 0.1], [50, 40, 30], "strictly increasing"),
    ([0.0, 0.2, 0.1], [50, 40, 30], "strictly increasing"),
    ([0.0, np.inf], [50, 40], "non-finite"),
    ([0.0, 0.1], [50, np.nan], "non-finite"),
    ([0.0, 0.1], [50, 101], r"\[0, 100\]"),
    ([0.0, 0.1], [0.5, -0.1], r"\[0, 100\]"),
    ([0.0, 0.1, 0.2], [50, 40], "last axis"),
])
def test_robustness_auc_validates(levels, rates, match):
    with pytest.raises(ValueError, match=match):
        metrics.robustness_auc(levels, rates)


# --------------------------------------------------------------------------- Frechet distance


@pytest.mark.parametrize("method", ["eigh", "sqrtm"])
def test_frechet_closed_forms(method):
    rng = np.random.default_rng(0)
    d = 5
    mu1, mu2 = rng.normal(size=d), rng.normal(size=d)
    cov = random_spd(rng, d)
    # Identical Gaussians -> 0; equal covariances -> ||mu1 - mu2||^2.
    assert metrics.frechet_distance_from_stats(mu1, cov, mu1, cov, method=method) == pytest.approx(0.0, abs=1e-9)
    assert metrics.frechet_distance_from_stats(mu1, cov, mu2, cov, method=method) == pytest.approx(
        np.sum((mu1 - mu2) ** 2), rel=1e-8)
    # Commuting (diagonal) covariances -> sum (sqrt a - sqrt b)^2.
    a, b = rng.uniform(0.1, 3, size=d), rng.uniform(0.1, 3, size=d)
    expected = np.sum((mu1 - mu2) ** 2) + np.sum((np.sqrt(a) - np.sqrt(b)) ** 2)
    got = metrics.frechet_distance_from_stats(mu1, np.diag(a), mu2, np.diag(b), method=method)
    assert got == pytest.approx(expected, rel=1e-10)
    # squared=False is the square root (the 2-Wasserstein distance itself).
    assert metrics.frechet_distance_from_stats(mu1, np.diag(a), mu2, np.diag(b), squared=False,
                                               method=method) == pytest.approx(np.sqrt(expected), rel=1e-10)


def test_frechet_1d_samples_closed_form():
    rng = np.random.default_rng(1)
    x, y = rng.normal(1.0, 2.0, size=(40, 1)), rng.normal(-0.5, 0.7, size=(25, 1))
    expected = (x.mean() - y.mean()) ** 2 + (x.std(ddof=1) - y.std(ddof=1)) ** 2
    assert metrics.gaussian_frechet_distance(x, y) == pytest.approx(expected, rel=1e-12)


def test_frechet_general_matches_fid_reference_and_is_symmetric_and_rotation_invariant():
    rng = np.random.default_rng(2)
    d = 6
    mu1, mu2 = rng.normal(size=d), rng.normal(size=d)
    cov1, cov2 = random_spd(rng, d), random_spd(rng, d)           # do not commute
    assert not np.allclose(cov1 @ cov2, cov2 @ cov1)
    reference = fid_reference(mu1, cov1, mu2, cov2)
    for method in ("eigh", "sqrtm"):
        forward = metrics.frechet_distance_from_stats(mu1, cov1, mu2, cov2, method=method)
        backward = metrics.frechet_distance_from_stats(mu2, cov2, mu1, cov1, method=method)
        assert forward == pytest.approx(reference, rel=1e-9)
        assert backward == pytest.approx(forward, rel=1e-9)
    rotation, _ = np.linalg.qr(rng.normal(size=(d, d)))
    rotated = metrics.frechet_distance_from_stats(rotation @ mu1, rotation @ cov1 @ rotation.T,
                                                  rotation @ mu2, rotation @ cov2 @ rotation.T)
    assert rotated == pytest.approx(reference, rel=1e-9)


def test_frechet_samples_is_the_stats_version_of_sample_moments():
    rng = np.random.default_rng(4)
    x, y = rng.normal(size=(30, 3)), rng.normal(size=(20, 3)) @ np.diag([1.0, 2.0, 0.5]) + 1.0
    expected = metrics.frechet_distance_from_stats(x.mean(0), np.cov(x.T), y.mean(0), np.cov(y.T))
    assert metrics.gaussian_frechet_distance(x, y) == pytest.approx(expected, rel=1e-12)
    assert metrics.gaussian_frechet_distance(x, y, method="sqrtm") == pytest.approx(expected, rel=1e-8)
    assert metrics.gaussian_frechet_distance(x, x) == pytest.approx(0.0, abs=1e-10)


def test_frechet_singular_covariances_are_stable():
    rng = np.random.default_rng(5)
    d = 8
    # Fewer samples than dimensions: both sample covariances are singular (rank 4 and 5).
    x, y = rng.normal(size=(5, d)), rng.normal(size=(6, d)) + 0.3
    got = metrics.gaussian_frechet_distance(x, y)
    assert np.isfinite(got) and got >= 0
    # The limit of slightly regularised covariances, computed with the reference formula.
    cov1, cov2 = np.cov(x.T), np.cov(y.T)
    jitter = 1e-10 * np.eye(d)
    limit = fid_reference(x.mean(0), cov1 + jitter, y.mean(0), cov2 + jitter)
    assert got == pytest.approx(limit, rel=1e-5)
    assert metrics.gaussian_frechet_distance(y, x) == pytest.approx(got, rel=1e-9)
    assert metrics.gaussian_frechet_distance(x, y, method="sqrtm") == pytest.approx(got, rel=1e-5)
    # Rank-one covariances with the same mean: W2^2 between degenerate 1-D Gaussians on two lines.
    u = np.array([1.0, 0.0]); v = np.array([0.0, 1.0])
    assert metrics.frechet_distance_from_stats(np.zeros(2), np.outer(u, u) * 4, np.zeros(2),
                                               np.outer(v, v)) == pytest.approx(4 + 1, rel=1e-10)


@pytest.mark.parametrize("args, match", [
    ((np.zeros(2), np.eye(3), np.zeros(2), np.eye(2)), r"expected \(2, 2\)"),
    ((np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]]), np.zeros(2), np.eye(2)), "not symmetric"),
    ((np.zeros(2), np.diag([1.0, -1.0]), np.zeros(2), np.eye(2)), "positive semi-definite"),
    ((np.zeros(2), np.eye(2), np.zeros(3), np.eye(3)), "different dimensions"),
    ((np.array([0.0, np.nan]), np.eye(2), np.zeros(2), np.eye(2)), "non-finite"),
])
def test_frechet_from_stats_validates(args, match):
    with pytest.raises(ValueError, match=match):
        metrics.frechet_distance_from_stats(*args)


def test_frechet_samples_validate():
    with pytest.raises(ValueError, match=r"\(n, d\)"):
        metrics.gaussian_frechet_distance(np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match="at least 2 samples"):
        metrics.gaussian_frechet_distance(np.zeros((1, 3)), np.zeros((4, 3)))
    with pytest.raises(ValueError, match="dimensions"):
        metrics.gaussian_frechet_distance(np.zeros((4, 3)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="method"):
        metrics.gaussian_frechet_distance(np.eye(3), np.eye(3), method="svd")


def test_frechet_per_step_matches_a_loop_over_steps_with_masks():
    rng = np.random.default_rng(6)
    n1, n2, steps, d = 9, 12, 7, 3
    x = rng.normal(size=(n1, steps, d)) + np.linspace(0, 1, steps)[None, :, None]
    y = rng.normal(size=(n2, steps, d))
    x_lengths = rng.integers(2, steps + 1, size=n1)
    x_lengths[0] = steps                                           # the last step has 1 valid x
    x_lengths[1:] = np.minimum(x_lengths[1:], steps - 1)
    y_lengths = rng.integers(3, steps + 1, size=n2)
    x_mask = np.arange(steps)[None, :] < x_lengths[:, None]
    y_mask = np.arange(steps)[None, :] < y_lengths[:, None]
    x_padded = np.where(x_mask[..., None], x, np.nan)               # NaN padding must be ignored
    got = metrics.frechet_distance_per_step(x_padded, y, x_mask=x_mask, y_mask=y_mask)
    assert got.shape == (steps,)
    for t in range(steps):
        xs, ys = x[x_mask[:, t], t], y[y_mask[:, t], t]
        if len(xs) < 2 or len(ys) < 2:
            assert np.isnan(got[t])
        else:
            assert got[t] == pytest.approx(metrics.gaussian_frechet_distance(xs, ys), rel=1e-9)
    assert np.isnan(got[-1]) and np.all(np.isfinite(got[:-1]))
    # Without masks every step counts; the sqrtm path agrees.
    unmasked = metrics.frechet_distance_per_step(x, y)
    np.testing.assert_allclose(unmasked, metrics.frechet_distance_per_step(x, y, method="sqrtm"), rtol=1e-7)
    np.testing.assert_allclose(unmasked[2], metrics.gaussian_frechet_distance(x[:, 2], y[:, 2]), rtol=1e-9)


def test_frechet_per_step_validates():
    x, y = np.zeros((4, 5, 2)), np.zeros((3, 5, 2))
    with pytest.raises(ValueError, match=r"\(n, T, d\)"):
        metrics.frechet_distance_per_step(np.zeros((4, 5)), y)
    with pytest.raises(ValueError, match="share T and d"):
        metrics.frechet_distance_per_step(x, np.zeros((3, 6, 2)))
    with pytest.raises(ValueError, match="bool"):
        metrics.frechet_distance_per_step(x, y, x_mask=np.ones((4, 5)))
    with pytest.raises(ValueError, match=r"expected \(4, 5\)"):
        metrics.frechet_distance_per_step(x, y, x_mask=np.ones((4, 4), dtype=bool))
    bad = x.copy(); bad[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="sample 1, step 2"):
        metrics.frechet_distance_per_step(bad, y)
    with pytest.raises(ValueError, match="min_samples"):
        metrics.frechet_distance_per_step(x, y, min_samples=1)


# --------------------------------------------------------------------------- over seeds


def test_mean_std_uses_sample_std():
    values = [84.0, 86.0, 81.0, 88.0, 85.0]
    mean, std = statistics.mean_std(values)
    assert mean == pytest.approx(84.8)
    assert std == pytest.approx(np.sqrt(sum((v - 84.8) ** 2 for v in values) / 4))
    assert statistics.format_mean_std(values) == f"84.80 ± {std:.2f}"
    one_mean, one_std = statistics.mean_std([70.0])
    assert one_mean == 70.0 and np.isnan(one_std)
    assert statistics.format_mean_std([70.0], digits=1) == "70.0"
    with pytest.raises(ValueError, match="empty"):
        statistics.mean_std([])
    with pytest.raises(ValueError, match="non-finite"):
        statistics.mean_std([1.0, np.nan])


def test_bootstrap_ci_equals_a_resampling_loop_and_is_seeded():
    values = np.array([74.0, 82.0, 84.4, 79.0, 81.5, 77.0])
    got = statistics.bootstrap_ci(values, n_resamples=500, confidence=0.9, seed=11)
    rng = np.random.default_rng(11)
    brute = [np.mean(values[rng.integers(0, len(values), size=len(values))]) for _ in range(500)]
    assert got["ci_low"] == pytest.approx(np.quantile(brute, 0.05))
    assert got["ci_high"] == pytest.approx(np.quantile(brute, 0.95))
    assert got["estimate"] == pytest.approx(values.mean())
    assert statistics.bootstrap_ci(values, n_resamples=500, confidence=0.9, seed=11) == got
    assert statistics.bootstrap_ci(values, n_resamples=500, confidence=0.9, seed=12) != got
    median = statistics.bootstrap_ci(values, statistic=np.median, n_resamples=500, seed=0)
    assert median["estimate"] == pytest.approx(np.median(values))
    assert median["ci_low"] <= median["estimate"] <= median["ci_high"]


def test_bootstrap_ci_width_matches_the_normal_approximation_for_a_large_sample():
    rng = np.random.default_rng(7)
    values = rng.normal(10.0, 2.0, size=400)
    got = statistics.bootstrap_ci(values, n_resamples=4000, seed=0)
    half_width = 1.96 * values.std(ddof=1) / np.sqrt(len(values))
    assert (got["ci_high"] - got["ci_low"]) / 2 == pytest.approx(half_width, rel=0.08)
    assert got["ci_low"] < values.mean() < got["ci_high"]
    constant = statistics.bootstrap_ci([3.0, 3.0, 3.0], n_resamples=100)
    assert constant["ci_low"] == constant["ci_high"] == 3.0


def test_bootstrap_ci_validates():
    with pytest.raises(ValueError, match="at least 2"):
        statistics.bootstrap_ci([1.0])
    with pytest.raises(ValueError, match="confidence"):
        statistics.bootstrap_ci([1.0, 2.0], confidence=1.5)
    with pytest.raises(ValueError, match="n_resamples"):
        statistics.bootstrap_ci([1.0, 2.0], n_resamples=0)
    with pytest.raises(ValueError, match="axis"):
        statistics.bootstrap_ci([1.0, 2.0], statistic=lambda v: float(np.mean(v)))
    with pytest.raises(ValueError, match="non-finite"):
        statistics.bootstrap_ci([1.0, np.inf])


def test_bootstrap_difference_equals_independent_resampling_loop():
    a = np.array([87.2, 88.0, 86.1, 89.0, 86.0])
    b = np.array([84.4, 85.0, 82.0, 86.5])
    got = statistics.bootstrap_difference(a, b, n_resamples=800, seed=3)
    rng = np.random.default_rng(3)
    means_a = [a[rng.integers(0, 5, size=5)].mean() for _ in range(800)]    # a's draws first,
    means_b = [b[rng.integers(0, 4, size=4)].mean() for _ in range(800)]    # then b's
    diffs = np.subtract(means_a, means_b)
    assert got["mean_diff"] == pytest.approx(a.mean() - b.mean())
    assert got["ci_low"] == pytest.approx(np.quantile(diffs, 0.025))
    assert got["ci_high"] == pytest.approx(np.quantile(diffs, 0.975))
    assert got["bootstrap_share_a_greater"] == pytest.approx(np.mean(diffs > 0))
    assert "prob_improvement" not in got        # that name is the Mann-Whitney quantity (test_statistics.py)
    # Swapping the groups mirrors the interval; equal groups have no improvement on average.
    swapped = statistics.bootstrap_difference(b, a, n_resamples=2000, seed=0)
    assert swapped["mean_diff"] == pytest.approx(-got["mean_diff"])
    assert swapped["ci_high"] < 0 and swapped["bootstrap_share_a_greater"] < 0.05
    rng = np.random.default_rng(8)
    same = rng.normal(size=50)
    tie = statistics.bootstrap_difference(same, same.copy(), n_resamples=4000, seed=1)
    assert 0.4 < tie["bootstrap_share_a_greater"] < 0.6 and tie["ci_low"] < 0 < tie["ci_high"]


@pytest.mark.parametrize("low, high, direction, margin, verdict", [
    (0.5, 3.0, "greater", 0.0, "reproduced"),
    (-0.5, 3.0, "greater", 0.0, "inconclusive"),
    (-3.0, -0.5, "greater", 0.0, "not reproduced"),
    (-3.0, 0.0, "greater", 0.0, "not reproduced"),     # a tie is not "greater"
    (0.5, 3.0, "greater", 1.0, "inconclusive"),         # better, but not by more than the margin
    (-3.0, -0.5, "less", 0.0, "reproduced"),
    (-3.0, 0.5, "less", 0.0, "inconclusive"),
    (0.0, 2.0, "less", 0.0, "not reproduced"),
    (-0.5, 3.0, "equal_or_greater", 1.0, "reproduced"),
    (-0.5, 3.0, "equal_or_greater", 0.0, "inconclusive"),
    (-3.0, -1.5, "equal_or_greater", 1.0, "not reproduced"),
    (-3.0, 0.5, "equal_or_less", 1.0, "reproduced"),
    (1.5, 3.0, "equal_or_less", 1.0, "not reproduced"),
    (-0.5, 0.5, "equal", 1.0, "reproduced"),
    (-0.5, 1.5, "equal", 1.0, "inconclusive"),
    (1.5, 3.0, "equal", 1.0, "not reproduced"),
    (0.0, 0.0, "equal", 0.0, "reproduced"),
])
def test_claim_verdict_rules(low, high, direction, margin, verdict):
    assert claim_rule.claim_verdict({"ci_low": low, "ci_high": high}, direction, margin) == verdict


def test_claim_verdict_on_a_bootstrap_result_and_validation():
    better = statistics.bootstrap_difference([88.0, 87.5, 89.0, 88.2], [80.0, 81.0, 79.5, 80.4], n_resamples=1000)
    assert claim_rule.claim_verdict(better, "greater") == "reproduced"
    assert claim_rule.claim_verdict(better, "less") == "not reproduced"
    with pytest.raises(ValueError, match="direction"):
        claim_rule.claim_verdict(better, "bigger")
    with pytest.raises(ValueError, match="margin"):
        claim_rule.claim_verdict(better, "greater", margin=-1.0)
    with pytest.raises(ValueError, match="low <= high"):
        claim_rule.claim_verdict({"ci_low": 2.0, "ci_high": 1.0})
    with pytest.raises(ValueError, match="ci_low"):
        claim_rule.claim_verdict({"mean_diff": 1.0})
