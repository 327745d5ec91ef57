"""The notebooks' Markdown helpers: rollout table, claims table, one section of a report."""

import pytest

from latentpi_lite.experiments.teaching import text as notebook_text


def _result(rates, auc, levels=(0.0, 0.14, 0.26)):
    return {"noise_levels": list(levels), "success_percent_per_level": list(rates), "robustness_auc": auc}


def test_rollout_markdown_has_one_line_per_policy_and_a_column_per_level():
    text = notebook_text.rollout_markdown({"latent PI": _result([95, 80, 60], 78.4),
                                           "random": _result([4, 5, 3], 4.2)})
    lines = text.splitlines()
    assert lines[2] == "| policy | 0 | 0.14 | 0.26 | robustness AUC |"
    assert lines[4] == "| latent PI | 95 | 80 | 60 | 78.4 |"
    assert lines[5] == "| random | 4 | 5 | 3 | 4.2 |"


def test_rollout_markdown_refuses_rows_on_different_grids():
    with pytest.raises(ValueError, match="'random': noise levels"):
        notebook_text.rollout_markdown({"latent PI": _result([95, 80, 60], 78.4),
                                        "random": _result([4, 5], 4.2, levels=(0.0, 0.5))})
    with pytest.raises(ValueError, match="at least one policy"):
        notebook_text.rollout_markdown({})


def _claim(number, verdicts, seeds=None, verdict="underpowered"):
    comparisons = [{"verdict": v, "seeds_to_resolve": s} for v, s in zip(verdicts, seeds or [None] * len(verdicts))]
    return {"number": number, "text": f"claim {number}", "verdict": verdict, "comparisons": comparisons}


def test_claim_counts_and_the_seeds_that_would_resolve_a_claim():
    claim = _claim(1, ["reproduced", "underpowered", "underpowered", "inconclusive"], [None, 12, 3400, None])
    assert notebook_text.claim_counts(claim) == {"reproduced": 1, "not reproduced": 0, "underpowered": 2,
                                                 "inconclusive": 1}
    assert notebook_text.seeds_to_resolve(claim) == "3,400"
    assert notebook_text.seeds_to_resolve(_claim(2, ["underpowered"], [None])) == "> 1,000,000"
    assert notebook_text.seeds_to_resolve(_claim(3, ["reproduced"], [None])) == "–"
    with pytest.raises(ValueError, match="unknown verdicts \\['maybe'\\]"):
        notebook_text.claim_counts(_claim(4, ["maybe"]))


def test_claims_markdown_reads_old_files_without_the_underpowered_verdict():
    old = [_claim(1, ["not reproduced", "inconclusive"], verdict="not reproduced")]   # no seeds_to_resolve
    for comparison in old[0]["comparisons"]:
        del comparison["seeds_to_resolve"]
    lines = notebook_text.claims_markdown(old).splitlines()
    assert lines[0].startswith("| # | claim | verdict | comparisons: reproduced / not reproduced / underpowered")
    assert lines[2] == "| 1 | claim 1 | **not reproduced** | 0 / 1 / 0 / 1 | – |"


def test_markdown_section_stops_at_the_next_heading():
    text = "# Report\n\nintro\n\n## Summary\n\n- a\n- b\n\n## The claims\n\n| x |\n"
    assert notebook_text.markdown_section(text, "Summary") == "## Summary\n\n- a\n- b\n"
    assert notebook_text.markdown_section(text, "The claims") == "## The claims\n\n| x |\n"
    with pytest.raises(ValueError, match="no section '## Setup'"):
        notebook_text.markdown_section(text, "Setup")
