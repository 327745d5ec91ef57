"""The verdicts' interval of a difference of means: Welch's against scipy, Hsu's df, the binomial floor,
and its coverage measured on simulated seeds (Beta seed effects plus binomial episodes)."""

import numpy as np
import pytest
import scipy.stats

from latentpi_lite.core import statistics
from latentpi_lite.core import intervals


def test_welch_satterthwaite_without_floor_is_scipys_welch_interval():
    a, b = [93.0, 96.0, 89.0], [91.0, 95.0, 96.0, 90.0]
    ours = intervals.welch_difference(a, b, confidence=0.95, df_rule="satterthwaite")
    test = scipy.stats.ttest_ind(a, b, equal_var=False)
    ci = test.confidence_interval(0.95)
    assert (ours["ci_low"], ours["ci_high"]) == pytest.approx((ci.low, ci.high), rel=1e-12)
    assert ours["df"] == pytest.approx(test.df) and ours["method"] == "welch_satterthwaite"


def test_hsu_df_is_the_smaller_arm_minus_one_and_widens_the_interval():
    a, b = [93.0, 96.0, 89.0], [91.0, 95.0, 96.0, 90.0, 92.0]
    hsu = intervals.welch_difference(a, b)
    welch = intervals.welch_difference(a, b, df_rule="satterthwaite")
    assert hsu["df"] == 2.0 and hsu["se"] == pytest.approx(welch["se"])
    half = scipy.stats.t.ppf(0.975, 2) * hsu["se"]
    assert (hsu["ci_low"], hsu["ci_high"]) == pytest.approx((hsu["mean_diff"] - half, hsu["mean_diff"] + half))
    assert hsu["ci_low"] < welch["ci_low"] and hsu["ci_high"] > welch["ci_high"]
    assert hsu["method"] == "welch_hsu" and intervals.INTERVAL_METHOD == "welch_hsu_binomial_floor"


def test_the_binomial_floor_keeps_tied_seeds_from_giving_a_zero_width_interval():
    tied = intervals.welch_difference([97.0, 97.0, 97.0], [90.0, 90.0, 90.0])
    assert tied["ci_low"] == tied["ci_high"] == 7.0                     # no floor: a point
    floored = intervals.welch_difference([97.0, 97.0, 97.0], [90.0, 90.0, 90.0], n_episodes=100)
    assert floored["se"] == pytest.approx(np.sqrt((97 * 3 / 100 + 90 * 10 / 100) / 3))
    assert floored["ci_low"] < 7.0 < floored["ci_high"]
    spread = intervals.welch_difference([80.0, 95.0, 60.0], [90.0, 70.0, 85.0], n_episodes=100)
    assert spread == intervals.welch_difference([80.0, 95.0, 60.0], [90.0, 70.0, 85.0]) | {
        "method": "welch_hsu_binomial_floor"}                            # seeds wider than the floor: no change
    with pytest.raises(ValueError, match="df_rule"):
        intervals.welch_difference([1.0, 2.0], [1.0, 2.0], df_rule="pooled")


def test_simulated_success_rates_have_the_true_mean():
    rng = np.random.default_rng(0)
    values = intervals.simulate_success_percent(rng, 0.9, 4.0, n_seeds=5, n_repeats=20_000)
    assert values.shape == (20_000, 5) and values.mean() == pytest.approx(90.0, abs=0.1)
    assert np.all((values >= 0) & (values <= 100)) and np.all(values == np.round(values))   # 100 episodes
    assert values.std() == pytest.approx(np.sqrt(16.0 + 9.0), rel=0.05)   # seed var + binomial var
    with pytest.raises(ValueError, match="too wide"):
        intervals.simulate_success_percent(rng, 0.97, 6.0, n_seeds=3, n_repeats=10)


def test_the_verdicts_interval_covers_at_least_93_percent_at_3_5_and_10_seeds():
    summary = intervals.coverage_summary(n_repeats=3000, seed=0)
    assert sorted(summary) == [3, 5, 10]
    for n, entry in summary.items():
        assert entry["min"] >= 0.93, (n, entry)
        assert entry["n_configurations"] == len(intervals.coverage_grid()) >= 40


def test_the_coverage_check_fails_an_interval_that_is_too_narrow():
    # A normal quantile instead of t's: at 3 seeds the same check measures well under 93 %.
    def normal_interval(a, b):
        diff, se, _ = intervals.welch_arrays(a, b, intervals.COVERAGE_EPISODES)
        return diff - 1.96 * se, diff + 1.96 * se

    assert intervals.coverage_summary(normal_interval, seeds=(3,), n_repeats=3000)[3]["min"] < 0.93


def test_power_with_hsus_df_is_lower_and_matches_simulation():
    # 3 seeds per arm: Hsu's test has 2 df, the pooled one 4; the same effect is detected less often.
    assert statistics.two_sample_power(3.0, 3, 3, df_rule="hsu") < statistics.two_sample_power(3.0, 3, 3)
    assert statistics.detectable_difference(3, 3, 1.0, df_rule="hsu") > statistics.detectable_difference(3, 3, 1.0)
    # Simulated: equal stds, the rejection rate of the verdicts' interval (no floor) at the detectable difference.
    rng = np.random.default_rng(5)
    d = statistics.detectable_difference(5, 5, 1.0, df_rule="hsu")
    a, b = d + rng.standard_normal((40_000, 5)), rng.standard_normal((40_000, 5))
    low, high = intervals.welch_interval_arrays(a, b)
    assert np.mean((low > 0) | (high < 0)) == pytest.approx(0.8, abs=0.02)
    with pytest.raises(ValueError, match="df_rule"):
        statistics.two_sample_power(1.0, 3, 3, df_rule="welch")


def test_a_two_cell_contrast_is_welchs_interval_and_a_shared_cell_counts_once():
    a, b, c = [93.0, 96.0, 89.0], [91.0, 95.0, 96.0, 90.0], [80.0, 84.0, 79.0]
    two = intervals.contrast_interval([a, b], [1.0, -1.0])
    welch = intervals.welch_difference(a, b, df_rule="satterthwaite")
    assert (two["ci_low"], two["ci_high"], two["df"]) == pytest.approx((welch["ci_low"], welch["ci_high"], welch["df"]))
    # mean of (a - b) and (a - c): a's weight is 1, and its variance enters once, not as two independent draws.
    pooled = intervals.contrast_interval([a, b, c], [1.0, -0.5, -0.5])
    assert pooled["estimate"] == pytest.approx(np.mean(a) - (np.mean(b) + np.mean(c)) / 2)
    assert pooled["se"] ** 2 == pytest.approx(np.var(a, ddof=1) / 3 + 0.25 * np.var(b, ddof=1) / 4
                                              + 0.25 * np.var(c, ddof=1) / 3)
    with pytest.raises(ValueError, match="one weight per cell"):
        intervals.contrast_interval([a, b], [1.0])


def test_the_pooled_interval_covers_at_least_93_percent_at_3_5_and_10_seeds():
    summary = intervals.pooled_coverage_summary(n_repeats=1500, seed=0)
    assert sorted(summary) == [3, 5, 10]
    for n, entry in summary.items():
        assert entry["min"] >= 0.93, (n, entry)
