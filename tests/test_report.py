"""The report: verdict rules, each claim's comparisons on made-up per-seed values, rendering."""

import json

import numpy as np
import pytest

from latentpi_lite.pipeline import report
from latentpi_lite.experiments import fetchpush_tables as ef
from latentpi_lite.experiments import fig2_letters as exl


def test_claim_texts_are_the_papers():
    assert len(report.CLAIM_TEXTS) == 5
    assert report.CLAIM_TEXTS[0] == "Latent PI attains the best success rate at C=20 and C=100 (Table Ia)."
    assert "Fig. 2" in report.CLAIM_TEXTS[4] and "plant noise" in report.CLAIM_TEXTS[4]


def test_combine_verdicts():
    assert report.combine_verdicts(["reproduced"] * 3) == "reproduced"
    assert report.combine_verdicts(["reproduced", "inconclusive"]) == "inconclusive"
    assert report.combine_verdicts(["reproduced", "inconclusive", "not reproduced"]) == "not reproduced"
    with pytest.raises(ValueError, match="non-empty"):
        report.combine_verdicts([])
    with pytest.raises(ValueError, match="verdicts must be"):
        report.combine_verdicts(["maybe"])


@pytest.mark.parametrize("a, b, direction, verdict", [
    ([80, 81, 82, 83, 84], [70, 71, 72, 73, 74], "greater", "reproduced"),
    ([70, 71, 72, 73, 74], [80, 81, 82, 83, 84], "greater", "not reproduced"),
    ([70, 80, 75, 72, 78], [74, 76, 79, 71, 73], "greater", "inconclusive"),
    ([75, 76, 75, 76, 75], [75, 75, 76, 76, 75], "equal_or_less", "reproduced"),   # within the margin
    ([80, 81, 82, 83, 84], [70, 71, 72, 73, 74], "equal_or_less", "not reproduced"),
    ([80], [70, 71], "greater", "inconclusive"),                                   # one seed: no CI
])
def test_a_comparison_judges_the_bootstrap_interval(a, b, direction, verdict):
    comparison = report.Comparison("Table Ia, C = 20", "latent PI", "latent P", direction,
                                   report.ON_PAR_MARGIN_POINTS, a, b).judge()
    assert comparison.verdict == verdict
    if len(a) >= 2:
        assert comparison.mean_diff == pytest.approx(np.mean(a) - np.mean(b))
        assert comparison.ci_low <= comparison.mean_diff <= comparison.ci_high
        assert 0.0 <= comparison.prob_improvement <= 1.0
    else:
        assert np.isnan(comparison.mean_diff)


def paper_like_values(shift_pi: float = 0.0, seed: int = 0) -> report.TableValues:
    """Five seeds per cell around the paper's means (std 0.3), latent PI shifted by ``shift_pi``."""
    rng = np.random.default_rng(seed)
    values = {}
    for table in ef.TABLES:
        values[table] = {}
        for cell in ef.table_cells(table):
            mean = ef.PAPER_VALUES[table][(cell.row, cell.method)][cell.column][0]
            mean += shift_pi if cell.method == "latent_pi" else 0.0
            values[table][(cell.method, cell.column)] = mean + 0.3 * rng.standard_normal(5)
    return values


def test_the_papers_own_means_reproduce_claim_1_and_a_lower_pi_does_not():
    claims = report.fetchpush_claims(paper_like_values())
    assert [c.number for c in claims] == [1, 2, 3, 4]
    # The paper's means: PI beats P and MDN by >= 2.8 points at C = 20 and 100.
    assert claims[0].verdict == "reproduced" and len(claims[0].comparisons) == 4
    # At C = 5 PI is 2.6 points above P's 74.4: not "on par or below" within 2 points.
    assert claims[1].verdict == "not reproduced"
    lowered = report.fetchpush_claims(paper_like_values(shift_pi=-20.0))
    assert lowered[0].verdict == "not reproduced" and lowered[0].counts()["not reproduced"] == 4
    assert lowered[1].verdict == "reproduced"
    # Claim 3: 9 comparisons per table at 50-100 % and "P > PI" at 25 %, on Ib and IIb.
    assert len(lowered[2].comparisons) == 20
    statements = [c.statement for c in lowered[2].comparisons]
    assert "Table Ib, 25 % data: latent P > latent PI" in statements
    assert "Table IIb, 100 % data: latent PI > BC" in statements
    assert len(lowered[3].comparisons) == 8


def fake_fig2_results(pi_offset: float) -> "exl.Fig2Results":
    rng = np.random.default_rng(3)
    levels = {"observation": np.array([0.0, 0.01, 0.1]), "plant": np.array([0.0, 0.02, 0.1])}
    curves = {}
    for space in exl.SPACES:
        for letter in ("a", "m"):
            for kind in exl.NOISE_KINDS:
                base = 1.0 + np.arange(3)[None, :, None] + 0.01 * rng.standard_normal((3, 3, 6))
                curves[(space, letter, kind, "latent_p")] = base
                curves[(space, letter, kind, "latent_pi")] = base + pi_offset
    return exl.Fig2Results(letters=("a", "m"), methods=("latent_pi", "latent_p"), levels=levels,
                           seeds={"latent_pi": (0, 1, 2), "latent_p": (0, 1, 2)}, curves=curves, examples={})


def test_letter_claim_compares_every_noisy_level_in_latent_space_with_a_position_check():
    closer = report.letter_claim(fake_fig2_results(pi_offset=-0.5))
    assert closer.verdict == "reproduced"
    assert len(closer.comparisons) == 2 * 2 * 2                      # letters x kinds x levels > 0
    assert all("latent" in c.source for c in closer.comparisons)
    assert len(closer.checks) == 8 and all("position" in c.source for c in closer.checks)
    assert report.letter_claim(fake_fig2_results(pi_offset=+0.5)).verdict == "not reproduced"


def test_rendered_report_holds_every_cell_every_claim_and_the_stage_times():
    values = paper_like_values(shift_pi=-20.0)
    claims = report.fetchpush_claims(values) + [report.letter_claim(fake_fig2_results(-0.5))]
    records = [{"job": {"method": "latent_pi"}, "result": {"train_wall_time_s": 30.0, "eval_wall_time_s": 90.0}}]
    stages = {"table_1a": {"wall_time_s": 600.0, "jobs_computed": 60, "jobs_cached": 0, "profile": "full",
                           "finished_utc": "2026-12-13T00:00:00", "git_commit": "abcdef1234567"}}
    header = {"profile": "full", "commit": "abcdef123456", "date_utc": "2026-12-13", "command": "cmd"}
    setup = report._setup_section(ef.sweep_settings("full"), exl.fig2_settings("full"))
    text = report.render_report(claims, values, stages, records, header, setup)
    assert "400 scripted-expert demonstrations" in text and "W = 3" in text
    for number, claim in enumerate(claims, start=1):
        assert f"### Claim {number}: {claim.verdict}" in text
    for table in ef.TABLES:
        for cell in ef.table_cells(table):
            paper_mean, paper_std = ef.PAPER_VALUES[table][(cell.row, cell.method)][cell.column]
            assert f"| {cell.row} |" in text and f"{paper_mean:.2f} ± {paper_std:.2f}" in text
    assert "| table_1a | 600 s (10.0 min) | 60 | 0 | full |" in text
    assert "Training 0.5 min, evaluation 1.5 min in all (75 % evaluation" in text
    as_json = report.claims_to_json(claims)
    assert json.loads(json.dumps(as_json, allow_nan=False)) == as_json
