"""The claim rule (intersection-union for "reproduced", Holm for "not reproduced") and its measured
error rates on claims 1-4 with the seed spreads of the committed full-profile records."""

import json
from pathlib import Path

import numpy as np
import pytest

from latentpi_lite.core import statistics
from latentpi_lite.core import intervals
from latentpi_lite.experiments.fetchpush import layout
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.fetchpush import tables as ef
from latentpi_lite.experiments import claim_rule
from latentpi_lite.pipeline import table_values, verdicts
from latentpi_lite.runner import sweep

RESULTS_FULL = Path(__file__).resolve().parents[1] / "results" / "full"


def _normalised(value):
    return json.loads(json.dumps(value))


def committed_full_values() -> table_values.TableValues:
    """Per-seed values of every table cell from the committed full-profile FetchPush records, matched on
    each job's method, C, data fraction, seed and params (not its key: that also hashes the code version
    and the demonstration files, which the checkout may not hold)."""
    settings = fs.sweep_settings("full")
    records = sweep.load_results(RESULTS_FULL, "fetchpush")
    by_fields = {}
    for record in records:
        job = record["job"]
        by_fields[(job["method"], job["n_skills"], float(job["data_fraction"]), job["seed"],
                   json.dumps(_normalised(job["params"]), sort_keys=True))] = record["result"]
    values: table_values.TableValues = {}
    for table in layout.TABLES:
        metric = layout.TABLE_SPECS[table]["metric"]
        values[table] = {}
        for cell in ef.table_cells(table):
            per_seed = []
            for seed in range(settings.n_seeds):
                job = ef.table_job(cell.method, cell.n_skills, cell.data_fraction, seed, settings,
                                   inputs={"robot_model": None})
                key = (cell.method, cell.n_skills, cell.data_fraction, seed,
                       json.dumps(_normalised(job.params), sort_keys=True))
                per_seed.append(by_fields[key][metric])
            values[table][(cell.method, cell.column)] = np.array(per_seed, dtype=float)
    return values


# ------------------------------------------------------------------------------ the rule on p-values

def test_holm_rejects_step_down_by_hand():
    # k = 4 at 0.05: thresholds 0.0125, 0.0167, 0.025, 0.05 on the sorted p-values.
    p = np.array([0.03, 0.001, 0.2, 0.012])
    np.testing.assert_array_equal(claim_rule.holm_reject(p, 0.05), [False, True, False, True])
    # The step-down stops at the first failure: 0.013 > 0.05/3 = 0.0167? no -> rejected; 0.04 > 0.025 -> stop.
    np.testing.assert_array_equal(claim_rule.holm_reject([0.001, 0.013, 0.04, 0.04], 0.05),
                                  [True, True, False, False])
    np.testing.assert_array_equal(claim_rule.holm_reject([[0.001, 0.9], [0.03, 0.02]], 0.05),
                                  [[True, False], [True, True]])


@pytest.mark.parametrize("direction, margin", [("greater", 0.0), ("greater", 1.0), ("less", 0.5),
                                               ("equal_or_greater", 2.0), ("equal_or_less", 2.0), ("equal", 2.0)])
def test_one_sided_p_values_read_the_same_as_the_95_percent_interval(direction, margin):
    rng = np.random.default_rng(4)
    for _ in range(200):
        a, b = rng.normal(0, 3, 3), rng.normal(rng.normal(0, 4), 3, 4)
        diff = intervals.welch_difference(a, b)
        holds, contradicts = claim_rule.one_sided_p_values(diff["mean_diff"], diff["se"], diff["df"], direction, margin)
        verdict = claim_rule.claim_verdict(diff, direction, margin)
        assert (holds <= claim_rule.LEVEL) == (verdict == "reproduced")
        assert (contradicts <= claim_rule.LEVEL) == (verdict == "not reproduced")


def test_decide_claims_is_intersection_union_then_holm():
    holds = np.array([[0.01, 0.02], [0.01, 0.2], [0.5, 0.5], [0.9, 0.5]])
    contradicts = np.array([[0.99, 0.98], [0.99, 0.8], [0.012, 0.5], [0.011, 0.5]])
    # Row 3: 0.012 <= 0.025 alone, but Holm over 2 needs <= 0.0125: still rejected; row 4 too.
    np.testing.assert_array_equal(claim_rule.decide_claims(holds, contradicts), [0, 2, 1, 1])
    np.testing.assert_array_equal(claim_rule.decide_claims([[0.5, 0.5]], [[0.013, 0.5]]), [2])
    np.testing.assert_array_equal(claim_rule.decide_claims([[0.5, 0.5]], [[0.013, 0.5]], holm=False), [1])


def test_least_favourable_means_put_every_comparison_on_its_boundary():
    c = claim_rule.SimulatedComparison
    means = claim_rule.least_favourable_means(3, [c(0, 1, "greater"), c(2, 0, "equal_or_greater", 2.0)])
    np.testing.assert_allclose(means, [0.0, 0.0, -2.0])
    with pytest.raises(ValueError, match="boundary"):
        claim_rule.least_favourable_means(2, [c(0, 1, "equal_or_less", 2.0), c(0, 1, "greater")])


def test_the_simulated_false_reproduced_rate_of_one_comparison_is_its_level():
    # 10 seeds, one arm without spread: the statistic is exactly t(9), Hsu's df is 9, the rate LEVEL.
    comparison = claim_rule.SimulatedComparison(0, 1, "greater")
    shares = claim_rule.simulate_claim([0.0, 0.0], [1.0, 1e-9], [10, 10], [comparison], n_repeats=20_000, seed=2)
    assert shares[0] == pytest.approx(claim_rule.LEVEL, abs=0.005)
    assert shares.sum() == pytest.approx(1.0)


# ------------------------------------------------------------------------------ claims 1-4, our seeds

@pytest.fixture(scope="module")
def our_claims():
    return verdicts.fetchpush_claims(committed_full_values(), n_episodes=fs.sweep_settings("full").evaluation.n_test_episodes,
                                     n_repeats=4000)


def test_claims_1_to_4_keep_both_error_rates_below_5_percent_with_our_seeds(our_claims):
    assert [c.number for c in our_claims] == [1, 2, 3, 4]
    for claim in our_claims:
        assert claim.false_reproduced_rate_if_equal <= 0.05, claim.number
        assert claim.false_not_reproduced_rate_if_paper_true <= 0.05, claim.number
        assert 0.0 <= claim.power_if_paper_true <= 1.0
    # The same check catches a rule whose tests are too lenient (each comparison at one-sided 0.25, no Holm).
    too_lenient = []
    for claim in our_claims:
        cells, stds, seeds, episodes, means, simulated = {}, [], [], [], [], []
        for c in claim.comparisons:
            index = []
            for cell, values, paper in ((c.a_cell, c.a_values, c.paper_a), (c.b_cell, c.b_values, c.paper_b)):
                if cell not in cells:
                    cells[cell] = len(stds)
                    stds.append(np.std(values, ddof=1)), seeds.append(len(values))
                    episodes.append(c.n_episodes), means.append(paper)
                index.append(cells[cell])
            simulated.append(claim_rule.SimulatedComparison(index[0], index[1], c.direction, c.margin))
        too_lenient.append(claim_rule.operating_characteristics(np.array(means), np.array(stds), seeds, simulated,
                                                                episodes, 4000, seed=claim.number, level=0.25,
                                                                holm=False))
    assert max(max(r["false_reproduced_rate_if_equal"], r["false_not_reproduced_rate_if_paper_true"])
               for r in too_lenient) > 0.05


def test_the_error_rates_are_seeded(our_claims):
    again = verdicts.claim_operating_characteristics(our_claims[2].comparisons, 4000, seed=3)
    assert again["false_not_reproduced_rate_if_paper_true"] == our_claims[2].false_not_reproduced_rate_if_paper_true


def test_counts_by_opponent_and_metric_count_each_comparison_once(our_claims):
    distinct = verdicts.distinct_comparisons(our_claims)
    assert sum(len(c.comparisons) for c in our_claims) == 36 and len(distinct) == 33   # 3 read by two claims
    rows = verdicts.counts_by_opponent(our_claims)
    assert sum(row["n"] for row in rows) == 33
    assert len({(row["a"], row["b"], row["metric"]) for row in rows}) == len(rows)
    for row in rows:
        assert row["n"] == sum(row[v] for v in verdicts.VERDICTS)
    # Table Ia C = 20 and Table Ib 100 % are the same models (latent PI and P at C = 20, all the data).
    ia = next(c for c in our_claims[0].comparisons if c.statement == "Table Ia, C = 20: latent PI higher than latent P")
    ib = next(c for c in our_claims[2].comparisons if c.statement == "Table Ib, 100 % data: latent PI higher than latent P")
    assert ia.identity == ib.identity and ia.a_values == ib.a_values


def test_each_comparison_says_whether_it_excludes_the_papers_size(our_claims):
    for claim in our_claims:
        for c in claim.comparisons:
            assert c.contradicts_paper_size == (not c.ci_low <= c.paper_diff <= c.ci_high)
            assert (c.p_paper_size <= 0.05) == c.contradicts_paper_size


def test_pooled_contrasts_average_the_distinct_strata_of_ia_and_ib():
    values = committed_full_values()
    pooled = {(c.b_label, c.metric): c for c in table_values.pooled_contrasts(values, n_episodes=100)}
    assert sorted(pooled) == [("MDN", "robustness AUC"), ("MDN", "success"),
                              ("latent P", "robustness AUC"), ("latent P", "success")]
    vs_p = pooled[("latent P", "success")]
    # Ib at 100 % is Ia at C = 20 (same models): 4 + 3 strata.
    assert len(vs_p.strata) == 7 and "Table Ib, 100 % data" not in vs_p.strata
    diffs = [values["table_1a"][("latent_pi", c)].mean() - values["table_1a"][("latent_p", c)].mean()
             for c in (5, 10, 20, 100)]
    diffs += [values["table_1b"][("latent_pi", f)].mean() - values["table_1b"][("latent_p", f)].mean()
              for f in (0.25, 0.5, 0.75)]
    assert vs_p.estimate == pytest.approx(np.mean(diffs))
    assert vs_p.ci_low < vs_p.estimate < vs_p.ci_high
    vs_mdn = pooled[("MDN", "success")]
    assert len(vs_mdn.strata) == 8                  # MDN (10) against PI (20) in Ib: no Ia pair is the same
    assert vs_mdn.contradicts_paper_size == (not vs_mdn.ci_low <= vs_mdn.paper_estimate <= vs_mdn.ci_high)
