"""Markdown for notebooks 04 and 07: a rollout table, the judged claims, one section of a report.

Each function takes plain data, as the package hands it to a notebook, and returns a Markdown
string for ``IPython.display.Markdown``; none of them runs or reads anything.

* :func:`rollout_markdown`: policies' success at each level of the noise grid and their
  robustness AUC (notebook 04; each row one result of
  :func:`~latentpi_lite.experiments.fetchpush.protocol.evaluate_policy`);
* :func:`claims_markdown`: the claims of a ``report_claims.json`` (notebook 07), with
  :func:`claim_counts` (comparisons per verdict) and :func:`seeds_to_resolve` (seeds per arm that
  would settle the underpowered ones);
* :func:`markdown_section`: one ``## `` section of a Markdown text (the report's summary).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from latentpi_lite.core import statistics
from latentpi_lite.experiments import claim_rule

#: The verdicts a comparison can get, in the order the report counts them.
VERDICT_ORDER = ("reproduced", "not reproduced", claim_rule.UNDERPOWERED, "inconclusive")


def rollout_markdown(rows: Mapping[str, Mapping[str, Any]]) -> str:
    """One line per policy: its success (%) at every noise level and its robustness AUC (%).

    ``rows``: ``{policy name: result}``, each result holding ``noise_levels`` (``(L,)``, the same
    grid for every row), ``success_percent_per_level`` (``(L,)``) and ``robustness_auc``.
    """
    if not rows:
        raise ValueError("rollout_markdown needs at least one policy, got none")
    levels = [float(level) for level in next(iter(rows.values()))["noise_levels"]]
    for name, result in rows.items():
        found = [float(level) for level in result["noise_levels"]]
        if found != levels or len(result["success_percent_per_level"]) != len(levels):
            raise ValueError(f"{name!r}: noise levels {found} with {len(result['success_percent_per_level'])} "
                             f"rates; the first row's grid is {levels}")
    header = ["policy", *(f"{level:g}" for level in levels), "robustness AUC"]
    lines = ["success (%) at each noise level (std in units of each noised channel's training std)", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, result in rows.items():
        rates = " | ".join(f"{rate:.0f}" for rate in result["success_percent_per_level"])
        lines.append(f"| {name} | {rates} | {result['robustness_auc']:.1f} |")
    return "\n".join(lines) + "\n"


def claim_counts(claim: Mapping[str, Any]) -> dict[str, int]:
    """``{verdict: number of comparisons}`` over :data:`VERDICT_ORDER`, counted from the claim's
    comparisons (so a file written before "underpowered" existed reads the same way)."""
    verdicts = [comparison["verdict"] for comparison in claim["comparisons"]]
    unknown = sorted(set(verdicts) - set(VERDICT_ORDER))
    if unknown:
        raise ValueError(f"claim {claim.get('number')}: unknown verdicts {unknown}; known: {VERDICT_ORDER}")
    return {verdict: verdicts.count(verdict) for verdict in VERDICT_ORDER}


def seeds_to_resolve(claim: Mapping[str, Any]) -> str:
    """The most seeds per arm any of the claim's underpowered comparisons needs, as text:
    ``"12"``, ``"> 1,000,000"`` (one needs more than :data:`statistics.MAX_SEEDS_SEARCHED`) or
    ``"–"`` (none is underpowered)."""
    needed = [comparison.get("seeds_to_resolve") for comparison in claim["comparisons"]
              if comparison["verdict"] == claim_rule.UNDERPOWERED]
    if not needed:
        return "–"
    if any(n is None for n in needed):
        return f"> {statistics.MAX_SEEDS_SEARCHED:,}"
    return f"{max(needed):,}"


def claims_markdown(claims: Sequence[Mapping[str, Any]]) -> str:
    """The claims of a ``report_claims.json`` as one Markdown table: number, text, verdict, the
    comparisons per verdict and the seeds per arm that would resolve the underpowered ones."""
    lines = ["| # | claim | verdict | comparisons: " + " / ".join(VERDICT_ORDER) + " | seeds per arm to resolve |",
             "|---|---|---|---|---|"]
    for claim in claims:
        counts = claim_counts(claim)
        lines.append(f"| {claim['number']} | {claim['text']} | **{claim['verdict']}** | "
                     + " / ".join(str(counts[verdict]) for verdict in VERDICT_ORDER)
                     + f" | {seeds_to_resolve(claim)} |")
    return "\n".join(lines) + "\n"


def markdown_section(text: str, title: str) -> str:
    """The section ``## {title}`` of ``text``, heading included, up to the next ``## `` heading
    (or the end); ValueError naming the headings there are if it has none."""
    lines = text.splitlines()
    heading = f"## {title}"
    if heading not in lines:
        found = [line for line in lines if line.startswith("## ")]
        raise ValueError(f"no section {heading!r}; the text has {found}")
    start = lines.index(heading)
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    return "\n".join(lines[start:end]).rstrip() + "\n"
