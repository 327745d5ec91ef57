"""Statistics over seeds against scipy, hand-computed examples, textbook power values and simulation."""

import numpy as np
import pytest
import scipy.stats

from latentpi_lite.core import statistics
from latentpi_lite.experiments import claim_rule


# --------------------------------------------------------------------------- probability of improvement

ISSUE_A = [48, 62, 35, 41, 58]
ISSUE_B = [35, 22, 47, 30, 42]


def test_probability_of_improvement_is_mann_whitney_over_pairs():
    # By hand: 48 and 62 and 58 beat all five; 35 beats 22, 30 and ties 35 (1/2); 41 beats 35, 22, 30.
    # (5 + 5 + 2.5 + 3 + 5) / 25 = 0.82.
    assert statistics.probability_of_improvement(ISSUE_A, ISSUE_B) == pytest.approx(0.82, abs=1e-12)
    assert statistics.probability_of_improvement(ISSUE_B, ISSUE_A) == pytest.approx(0.18, abs=1e-12)
    # The bootstrap share of replicates with mean A > mean B is a different number (near 0.99 here).
    share = statistics.bootstrap_difference(ISSUE_A, ISSUE_B, seed=0)["bootstrap_share_a_greater"]
    assert share > 0.95
    rng = np.random.default_rng(0)
    a, b = rng.integers(0, 6, size=7).astype(float), rng.integers(0, 6, size=4).astype(float)   # many ties
    pairs = [(x > y) + 0.5 * (x == y) for x in a for y in b]
    assert statistics.probability_of_improvement(a, b) == pytest.approx(np.mean(pairs), abs=1e-12)
    assert statistics.probability_of_improvement([3.0, 3.0], [3.0, 3.0, 3.0]) == 0.5
    with pytest.raises(ValueError, match="non-finite"):
        statistics.probability_of_improvement([1.0, np.nan], [1.0])


# --------------------------------------------------------------------------- bootstrap against scipy


def scipy_percentile_with_resamples(samples, statistic, n_resamples, confidence, seed):
    """scipy.stats.bootstrap(method="percentile") and the resample indices it drew, one array per sample."""
    drawn = []

    def recording(*resampled, axis=-1):
        drawn.append([np.asarray(r) for r in resampled])
        return statistic(*resampled, axis=axis)

    result = scipy.stats.bootstrap(samples, recording, n_resamples=n_resamples, method="percentile",
                                   confidence_level=confidence, vectorized=True, rng=np.random.default_rng(seed))
    indices = []
    for position, sample in enumerate(samples):
        sample = np.asarray(sample)
        resampled = np.concatenate([batch[position] for batch in drawn if batch[position].ndim == 2])
        order = np.argsort(sample)
        index = order[np.searchsorted(sample[order], resampled)]     # the values are distinct
        np.testing.assert_array_equal(sample[index], resampled)
        indices.append(index)
    return result.confidence_interval, indices


def test_bootstrap_ci_equals_scipy_percentile_on_the_same_resamples():
    # Continuous values, so that neighbouring replicate statistics differ and the quantile rule matters.
    values = np.random.default_rng(1).normal(80.0, 5.0, size=15)
    for statistic, confidence in ((np.mean, 0.95), (np.mean, 0.9), (np.std, 0.8)):
        interval, (indices,) = scipy_percentile_with_resamples((values,), statistic, 999, confidence, seed=5)
        ours = statistics.bootstrap_ci(values, statistic=statistic, confidence=confidence, resample_indices=indices)
        assert ours["n_resamples"] == 999
        assert ours["ci_low"] == pytest.approx(interval.low, abs=1e-12)
        assert ours["ci_high"] == pytest.approx(interval.high, abs=1e-12)


def test_bootstrap_difference_equals_scipy_percentile_on_the_same_resamples():
    rng = np.random.default_rng(2)
    a, b = rng.normal(87.0, 2.0, size=12), rng.normal(84.0, 3.0, size=9)

    def difference(x, y, axis=-1):
        return np.mean(x, axis=axis) - np.mean(y, axis=axis)

    interval, indices = scipy_percentile_with_resamples((a, b), difference, 2000, 0.95, seed=2)
    ours = statistics.bootstrap_difference(a, b, resample_indices=tuple(indices))
    assert ours["ci_low"] == pytest.approx(interval.low, abs=1e-12)
    assert ours["ci_high"] == pytest.approx(interval.high, abs=1e-12)
    # Resampled differently, the interval moves: the equality above is not an accident of the data.
    other = statistics.bootstrap_difference(a, b, resample_indices=(indices[0][::-1], indices[1]))
    assert (other["ci_low"], other["ci_high"]) != (ours["ci_low"], ours["ci_high"])


@pytest.mark.parametrize("chunk_elements", [4_000_000, 7])           # one chunk, and many small ones
def test_the_exposed_indices_are_the_ones_the_seeded_bootstrap_draws(monkeypatch, chunk_elements):
    monkeypatch.setattr(statistics, "_BOOTSTRAP_CHUNK_ELEMENTS", chunk_elements)
    a, b = np.array([1.0, 4.0, 2.5, 8.0, 3.0]), np.array([2.0, 0.5, 1.5, 6.0])
    rng = np.random.default_rng(3)
    indices = (statistics.bootstrap_resample_indices(5, 300, rng), statistics.bootstrap_resample_indices(4, 300, rng))
    assert indices[0].shape == (300, 5) and indices[1].shape == (300, 4)
    assert statistics.bootstrap_difference(a, b, n_resamples=300, seed=3) == \
        statistics.bootstrap_difference(a, b, resample_indices=indices)
    single = statistics.bootstrap_resample_indices(5, 300, np.random.default_rng(4))
    assert statistics.bootstrap_ci(a, n_resamples=300, seed=4) == statistics.bootstrap_ci(a, resample_indices=single)


def test_percentile_interval_and_index_validation():
    replicates = np.arange(101, dtype=float)
    assert statistics.percentile_interval(replicates, 0.9) == pytest.approx((5.0, 95.0))
    with pytest.raises(ValueError, match="confidence"):
        statistics.percentile_interval(replicates, 1.0)
    with pytest.raises(ValueError, match=r"shape \(n_resamples, 3\)"):
        statistics.bootstrap_ci([1.0, 2.0, 3.0], resample_indices=np.zeros((10, 2), dtype=int))
    with pytest.raises(ValueError, match=r"in \[0, 3\)"):
        statistics.bootstrap_ci([1.0, 2.0, 3.0], resample_indices=np.full((10, 3), 3))
    with pytest.raises(ValueError, match="pair"):
        statistics.bootstrap_difference([1.0, 2.0], [3.0, 4.0], resample_indices=np.zeros((4, 2), dtype=int))
    with pytest.raises(ValueError, match="must be equal"):
        statistics.bootstrap_difference([1.0, 2.0], [3.0, 4.0], resample_indices=(
            np.zeros((4, 2), dtype=int), np.zeros((5, 2), dtype=int)))
    with pytest.raises(ValueError, match="Generator"):
        statistics.bootstrap_resample_indices(3, 10, rng=0)


# --------------------------------------------------------------------------- power


def test_power_matches_the_textbook_values():
    # Two-sided two-sample t-test, alpha 0.05: d = 0.5 with 64 per arm has power 0.8015 (G*Power);
    # 80 % power needs 64 per arm at d = 0.5 and 26 at d = 0.8.
    assert statistics.two_sample_power(0.5, 64, 64) == pytest.approx(0.8015, abs=5e-4)
    assert statistics.two_sample_power(0.0, 5, 5) == pytest.approx(0.05, abs=1e-9)    # no effect: alpha
    assert statistics.seeds_to_detect(0.5, 1.0) == 64
    assert statistics.seeds_to_detect(8.0, 10.0) == 26                                 # d = 0.8, in points
    assert statistics.seeds_to_detect(0.2, 1.0) == 394
    assert statistics.seeds_to_detect(-8.0, 10.0) == 26                                 # two-sided


def test_power_agrees_with_simulated_t_tests():
    n = 5
    detectable = statistics.detectable_difference(n, n, std=1.0)
    assert 1.9 < detectable < 2.1                       # with 5 seeds per arm: about two stds
    rng = np.random.default_rng(0)
    a = rng.normal(detectable, 1.0, size=(40_000, n))
    b = rng.normal(0.0, 1.0, size=(40_000, n))
    rejected = scipy.stats.ttest_ind(a, b, axis=1).pvalue < 0.05
    assert rejected.mean() == pytest.approx(0.8, abs=0.01)


def test_detectable_difference_inverts_power_and_scales_with_the_std():
    for n_a, n_b in ((2, 2), (5, 5), (5, 3), (30, 30)):
        effect = statistics.detectable_difference(n_a, n_b, std=1.0)
        assert statistics.two_sample_power(effect, n_a, n_b) == pytest.approx(0.8, abs=1e-9)
    assert statistics.detectable_difference(5, 5, std=12.0) == pytest.approx(12 * statistics.detectable_difference(5, 5, 1.0))
    assert statistics.detectable_difference(5, 5, std=0.0) == 0.0
    assert statistics.detectable_difference(5, 5, std=1.0, power=0.9) > statistics.detectable_difference(5, 5, std=1.0)
    # seeds_to_detect is the first n at which the gap is detectable.
    n = statistics.seeds_to_detect(2.8, 11.0)
    assert statistics.detectable_difference(n, n, 11.0) <= 2.8 < statistics.detectable_difference(n - 1, n - 1, 11.0)


def test_seeds_to_detect_edge_cases_and_validation():
    assert statistics.seeds_to_detect(0.0, 3.0) is None              # no number of seeds detects no gap
    assert statistics.seeds_to_detect(1.0, 0.0) == 2                 # no spread: the smallest sample
    assert statistics.seeds_to_detect(1e-3, 10.0, max_seeds=1000) is None
    # d = 0.01: about the normal approximation 2 (z_0.975 + z_0.8)^2 / d^2 = 156 978 seeds per arm.
    assert statistics.seeds_to_detect(0.1, 10.0) == pytest.approx(2 * (1.959964 + 0.841621) ** 2 * 1e4, rel=1e-4)
    assert statistics.pooled_std([1.0, 3.0], [2.0, 2.0, 8.0]) == pytest.approx(np.sqrt((2 + 24) / 3))
    with pytest.raises(ValueError, match="n_a"):
        statistics.two_sample_power(1.0, 1, 5)
    with pytest.raises(ValueError, match="std"):
        statistics.detectable_difference(5, 5, std=-1.0)
    with pytest.raises(ValueError, match="power must exceed alpha"):
        statistics.detectable_difference(5, 5, std=1.0, power=0.01)
    with pytest.raises(ValueError, match="difference"):
        statistics.seeds_to_detect(np.nan, 1.0)


# --------------------------------------------------------------------------- claims and power


@pytest.mark.parametrize("difference, direction, margin, gap", [
    (2.8, "greater", 0.0, 2.8),
    (2.8, "greater", 1.0, 1.8),
    (-2.0, "less", 0.5, 1.5),
    (-3.33, "equal_or_less", 2.0, 5.33),       # Table Ia, C = 10: PI 3.33 below P, "on par or below"
    (2.6, "equal_or_less", 2.0, -0.6),         # Table Ia, C = 5: the paper's own PI is 2.6 above P
    (0.38, "equal_or_greater", 2.0, 2.38),
    (-1.0, "equal", 2.0, 1.0),
])
def test_claim_gap_is_the_distance_inside_the_claimed_region(difference, direction, margin, gap):
    assert claim_rule.claim_gap(difference, direction, margin) == pytest.approx(gap)


def test_powered_verdict_rules():
    # A wrong-side interval is a detected reversal: it stays "not reproduced" whatever the gap.
    assert claim_rule.powered_verdict("not reproduced", gap=2.8, detectable=20.0) == "not reproduced"
    assert claim_rule.powered_verdict("inconclusive", gap=2.8, detectable=20.0) == "underpowered"
    assert claim_rule.powered_verdict("reproduced", gap=2.8, detectable=20.0) == "reproduced"
    assert claim_rule.powered_verdict("not reproduced", gap=25.0, detectable=20.0) == "not reproduced"
    assert claim_rule.powered_verdict("not reproduced", gap=-0.6, detectable=20.0) == "not reproduced"
    assert claim_rule.powered_verdict("inconclusive", gap=None, detectable=20.0) == "inconclusive"
    with pytest.raises(ValueError, match="interval_verdict"):
        claim_rule.powered_verdict("underpowered", gap=1.0, detectable=2.0)
