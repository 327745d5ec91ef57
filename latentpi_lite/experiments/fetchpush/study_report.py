"""The training study's outputs: ``convergence.csv``, ``convergence.png``, ``convergence.md``, and
the ``convergence`` stage of ``reproduce``.

:func:`curve_rows` flattens every study record to one row per model and checkpoint;
:func:`selection_rules` compares ways of picking the kept parameters by the test success they
give; :func:`plateau_budgets` says, per method, the fewest updates within ``tolerance`` points of
its plateau (what the profiles are sized from). :func:`calibrate` writes the study's choices (N,
lambda, the budgets) into the package's calibration data, when asked only: the ``convergence``
stage never does. The runs themselves: :mod:`.study` (its settings: :mod:`.study_settings`).
"""

from __future__ import annotations

import csv
import io
import time
from typing import Any

import numpy as np

from latentpi_lite.context import RunContext
from latentpi_lite.experiments import methods, paper
from latentpi_lite.experiments.fetchpush import calibrated
from latentpi_lite.experiments.fetchpush import study as ts
from latentpi_lite.experiments.fetchpush import study_settings as tss
from latentpi_lite.experiments.stage import StageOutput

CSV_COLUMNS = ("part", "variant", "method", "label", "n_skills", "seed", "n_train_episodes", "action_weight",
               "normalizer_std_floor", "batch_size", "precision", "schedule", "updates", "sequences_seen",
               "test_success_percent", "validation_rollout_success_percent", "validation_action_mse",
               "ema_test_success_percent", "ema_validation_rollout_success_percent", "ema_validation_action_mse")


def paper_full_data() -> dict[str, float]:
    """Paper Table Ib at 100 % of the data, per method (the curves' reference lines), in %."""
    return {method: columns[1.0][0] for (_, method), columns in paper.table_values("table_1b").items()}


def _variant(params: dict[str, Any]) -> str:
    for name, changes in tss.VARIANTS.items():
        if params["study.part"] == "variant" and all(params.get(k) == v for k, v in changes.items()):
            return name
    return ""


def curve_rows(records: list[dict]) -> list[dict[str, Any]]:
    """One row per record and checkpoint (:data:`CSV_COLUMNS`), in the records' order."""
    rows = []
    for record in records:
        job, result = record["job"], record["result"]
        params = dict(job["params"])
        batch = int(params["train.batch_size"])
        for index, updates in enumerate(result["checkpoints"]):
            average = {name: (result[name][index] if result[name] else "") for name in
                       ("ema_test_success_percent", "ema_validation_rollout_success_percent")}
            if result["ema_validation_action_mse"]:
                average["ema_validation_action_mse"] = round(result["ema_validation_action_mse"][index], 6)
            rows.append(average | {
                "part": result["part"], "variant": _variant(params), "method": job["method"],
                "label": methods.LABELS[job["method"]], "n_skills": job["n_skills"] or "", "seed": job["seed"],
                "n_train_episodes": result["n_train_episodes"],
                "action_weight": params.get("model.action_weight", ""),
                "normalizer_std_floor": params["model.normalizer_std_floor"], "batch_size": batch,
                "precision": params["train.precision"], "schedule": params["train.schedule"],
                "updates": updates, "sequences_seen": updates * batch,
                "test_success_percent": result["test_success_percent"][index],
                "validation_rollout_success_percent": result["validation_rollout_success_percent"][index],
                "validation_action_mse": round(result["validation_action_mse"][index], 6)})
    return rows


def render_csv(rows: list[dict[str, Any]]) -> str:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buffer.getvalue()


def _by_method(records: list[dict]) -> dict[str, list[dict]]:
    out: dict[str, list[dict]] = {}
    for record in records:
        out.setdefault(record["job"]["method"], []).append(record["result"])
    return out


def mean_curves(records: list[dict], average: bool = False) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``{method: (checkpoints, success (n_seeds, K))}`` of the curve part: the raw parameters'
    test success, or (``average``) the parameter average's where the runs kept one."""
    name = "ema_test_success_percent" if average else "test_success_percent"
    return {method: (np.array(results[0]["checkpoints"]), np.array([r[name] for r in results], dtype=float))
            for method, results in _by_method(records).items() if all(r[name] for r in results)}


def selection_rules(records: list[dict]) -> dict[str, dict[str, float]]:
    """Mean test success per method (curve part) of ways to pick the kept parameters: ``final``
    (the raw parameters after the last checkpoint), ``final_average`` (the parameter average's
    there), ``kept`` (the trainer's: its ``select_by`` epoch, of the average where it keeps one),
    ``validation_rollouts`` and ``average_validation_rollouts`` (the checkpoint with the most
    validation-rollout successes, raw or averaged; ties: the later one) and, for reference only,
    ``best_test`` (an oracle that peeks at the test episodes). Rules a run cannot give are absent."""
    table: dict[str, dict[str, float]] = {}
    for method, results in _by_method(records).items():
        picks: dict[str, list[float]] = {}
        for r in results:
            rules = {"final": r["test_success_percent"][-1], "kept": r["kept_test_success_percent"],
                     "best_test": max(r["test_success_percent"] + r["ema_test_success_percent"])}
            for prefix, test, rollout in (("", "test_success_percent", "validation_rollout_success_percent"),
                                          ("average_", "ema_test_success_percent",
                                           "ema_validation_rollout_success_percent")):
                if r[rollout]:
                    rollouts = np.array(r[rollout])
                    rules[f"{prefix}validation_rollouts"] = r[test][int(np.flatnonzero(rollouts == rollouts.max())[-1])]
            if r["ema_test_success_percent"]:
                rules["final_average"] = r["ema_test_success_percent"][-1]
            for rule, value in rules.items():
                picks.setdefault(rule, []).append(value)
        table[method] = {rule: float(np.mean(values)) for rule, values in picks.items() if len(values) == len(results)}
    return table


def plateau_budgets(records: list[dict], tolerance: float = 3.0, average: bool = True) -> dict[str, dict[str, float]]:
    """Per method: ``plateau`` (the highest seed-mean test success over the checkpoints; with 3
    seeds of 100 episodes this maximum is biased up by about one standard error) and ``updates``,
    the first checkpoint whose seed mean is within ``tolerance`` points of it. ``average``: of
    the parameter average's curve where the runs kept one (the raw curve otherwise)."""
    out = {}
    curves = mean_curves(records, average=True) if average else {}
    for method, (checkpoints, success) in (curves or mean_curves(records)).items():
        means = success.mean(axis=0)
        level = float(means.max())
        first = int(np.flatnonzero(means >= level - tolerance)[0])
        out[method] = {"plateau": level, "updates": int(checkpoints[first]),
                       "final_std": float(success[:, -1].std(ddof=1)) if len(success) > 1 else float("nan")}
    return out


def _weight_key(record: dict) -> tuple[str, float, float]:
    params = dict(record["job"]["params"])
    return record["job"]["method"], float(params["model.action_weight"]), float(params["model.normalizer_std_floor"])


def gradient_ratios(records: list[dict]) -> dict[tuple[str, float, float], dict[str, float]]:
    """``{(method, lambda, normaliser floor): {"initial": r, "final": r}}``: the seed-mean ratio of
    the encoder gradient norms of the reconstruction and the (unweighted) action term, weight part."""
    out: dict[tuple[str, float, float], dict[str, list[float]]] = {}
    for record in records:
        norms = record["result"]["encoder_gradient_norms"]
        key = _weight_key(record)
        for when in ("initial", "final"):
            if when in norms:
                ratio = norms[when]["reconstruction"] / max(norms[when]["action"], 1e-12)
                out.setdefault(key, {}).setdefault(when, []).append(ratio)
    return {key: {when: float(np.mean(values)) for when, values in ratios.items()} for key, ratios in out.items()}


def weight_table(records: list[dict]) -> dict[tuple[str, float, float], dict[str, float]]:
    """``{(method, lambda, normaliser floor): {"validation": mean, "test": mean}}`` at the last
    weight checkpoint, seed means, of the averaged parameters where the runs keep an average (the
    recipe's kept parameters; the rule, :func:`ts.choose_action_weight`, reads the raw ones)."""
    out: dict[tuple[str, float, float], dict[str, list[float]]] = {}
    for record in records:
        key = _weight_key(record)
        cell = out.setdefault(key, {"validation": [], "test": []})
        result = record["result"]
        cell["validation"].append((result["ema_validation_rollout_success_percent"]
                                   or result["validation_rollout_success_percent"])[-1])
        cell["test"].append((result["ema_test_success_percent"] or result["test_success_percent"])[-1])
    return {key: {name: float(np.mean(values)) for name, values in cell.items()} for key, cell in out.items()}


def plot_study(study: tss.StudySettings, results: ts.StudyResults):
    """Three panels: success against updates (curve part, variants as markers), BC's plateau
    against the number of demonstrations (size part, the paper's BC row at the chosen N), and
    validation success against the action weight (weight part)."""
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, 3, figsize=(16, 4.8), constrained_layout=True)
    colours = dict(zip(methods.METHODS, ("tab:gray", "tab:green", "tab:orange", "tab:blue")))
    _plot_curves(axes[0], study, results, colours)
    _plot_sizes(axes[1], study, results, colours)
    _plot_weights(axes[2], study, results, colours)
    return figure


def _plot_curves(ax, study: tss.StudySettings, results: ts.StudyResults, colours: dict[str, str]) -> None:
    """Panel (a): success against updates per method (parameter average: seeds and mean; raw
    parameters dashed; the paper dotted), the variants as markers."""
    averaged = mean_curves(results.records["curve"], average=True)
    for method, (checkpoints, success) in mean_curves(results.records["curve"]).items():
        main = averaged.get(method, (checkpoints, success))[1]
        for row in main:
            ax.plot(checkpoints, row, color=colours[method], alpha=0.25, lw=0.8)
        ax.plot(checkpoints, main.mean(0), color=colours[method], marker="o", lw=2, label=methods.LABELS[method])
        if method in averaged:
            ax.plot(checkpoints, success.mean(0), color=colours[method], ls="--", lw=1)
        ax.axhline(paper_full_data()[method], color=colours[method], ls=":", lw=1)
    for record in results.records.get("variant", []):
        result, job = record["result"], record["job"]
        batch = int(dict(job["params"])["train.batch_size"])
        scale = batch / study.recipe.train.batch_size
        marker = "s" if _variant(dict(job["params"])) == "cosine" else "^"
        ax.scatter(np.array(result["checkpoints"]) * scale,
                   result["ema_test_success_percent"] or result["test_success_percent"],
                   color=colours[job["method"]], marker=marker, s=18, alpha=0.7)
    ax.set_xscale("log")
    ax.set_xlabel(f"Adam updates (batch {study.recipe.train.batch_size}; variants in batch-"
                  f"{study.recipe.train.batch_size} equivalents)")
    ax.set_ylabel("clean test success (%)")
    ax.set_title(f"(a) success vs updates, N = {results.n_demos}, lambda = {results.action_weight:g}\n"
                 "parameter average: seeds and mean; dashed: raw parameters (mean); dotted: paper (100 %);\n"
                 "squares: cosine, triangles: batch 64 bf16 (averaged where kept)",
                 fontsize=9)
    ax.set_ylim(0, 100)
    ax.legend(fontsize=8, loc="lower right")


def _plot_sizes(ax, study: tss.StudySettings, results: ts.StudyResults, colours: dict[str, str]) -> None:
    """Panel (b): BC's plateau against the number of demonstrations, with the paper's BC row at the chosen N."""
    sizes = ts.bc_sizes(study, results.records["size"], results.results_dir)
    xs = np.array(sorted(sizes))
    ax.plot(xs, [np.mean(sizes[x]) for x in xs], color=colours["bc"], marker="o", label="BC plateau (ours)")
    for x in xs:
        ax.scatter([x] * len(sizes[x]), sizes[x], color=colours["bc"], s=10, alpha=0.5)
    paper_x = [round(f * results.n_demos) for f in tss.DATA_FRACTIONS]
    ax.plot(paper_x, ts.paper_bc_row(), color="black", ls="--", marker="x", label=f"paper BC row at N = {results.n_demos}")
    ax.set_xlabel("training demonstrations")
    ax.set_ylabel("clean test success (%)")
    ax.set_ylim(0, 100)
    ax.set_title("(b) BC at its plateau vs data size (the rule that picks N)", fontsize=9)
    ax.legend(fontsize=8)


def _plot_weights(ax, study: tss.StudySettings, results: ts.StudyResults, colours: dict[str, str]) -> None:
    """Panel (c): validation (and test) success of the latent models against the action weight."""
    table = weight_table(results.records["weight"])
    floor = study.recipe.model.normalizer_std_floor
    arms = [(method, floor, "-", "") for method, _ in ts.WEIGHT_METHODS]
    arms += [(method, tss.CAUSE_CHANGES["model.normalizer_std_floor"], "--", ", no normaliser floor")
             for method, _ in ts.CAUSE_METHODS]
    for method, arm_floor, style, suffix in arms:
        weights = sorted(w for m, w, f in table if m == method and f == arm_floor)
        if not weights:
            continue
        ax.plot(weights, [table[(method, w, arm_floor)]["validation"] for w in weights], color=colours[method],
                ls=style, marker="o", label=f"{methods.LABELS[method]}{suffix} (validation)")
        ax.plot(weights, [table[(method, w, arm_floor)]["test"] for w in weights], color=colours[method], ls=style,
                marker=".", alpha=0.4, label=f"{methods.LABELS[method]}{suffix} (test)")
    ax.set_xscale("log")
    ax.set_xlabel("action weight lambda")
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 100)
    ax.set_title(f"(c) latent models vs lambda after {study.weight_checkpoints[-1]} updates (seed means)",
                 fontsize=9)
    ax.legend(fontsize=8)


def render_markdown(study: tss.StudySettings, results: ts.StudyResults, tolerance: float = 3.0) -> str:
    """The study's findings as Markdown: the two choices with their evidence, the selection rules,
    the plateau budgets and the seconds per update."""
    lines = ["# FetchPush training study", "",
             f"Recipe: {study.recipe.train.batch_size} sequences a batch, learning rate "
             f"{study.recipe.train.learning_rate:g} ({study.recipe.train.schedule}), "
             f"{study.recipe.evaluation.n_test_episodes} clean test episodes and "
             f"{study.n_validation_rollouts} validation rollouts per checkpoint.", ""]
    lines += _size_section(study, results)
    lines += _weight_section(study, results)
    lines += _curve_section(study, results, tolerance)
    lines += _rules_section(results)
    if results.records.get("variant"):
        lines += _variant_section(study, results)
    lines += _seconds_section(results)
    return "\n".join(lines) + "\n"


def _size_section(study: tss.StudySettings, results: ts.StudyResults) -> list[str]:
    """Markdown lines: BC's plateau per data size and seed, and the chosen N."""
    lines = ["## Data size (BC alone)", "",
             f"BC plateau = test success of the parameters early stopping keeps (best validation loss) "
             f"over {study.size_checkpoints[-1]} updates, {study.size_seeds} seeds.", "",
             "| demonstrations | BC plateau per seed | mean |", "|---|---|---|"]
    sizes = ts.bc_sizes(study, results.records["size"], results.results_dir)
    for size in sorted(sizes):
        lines.append(f"| {size} | {', '.join(f'{v:.1f}' for v in sizes[size])} | {np.mean(sizes[size]):.1f} |")
    return lines + ["", "Root-mean-square distance of BC's row (25 / 50 / 75 / 100 % of N) from the paper's "
                    f"{list(ts.paper_bc_row())}: " + ", ".join(f"N = {n}: {d:.1f}" for n, d in results.n_demos_distances.items())
                    + f". **Chosen N = {results.n_demos}.**", ""]


def _weight_section(study: tss.StudySettings, results: ts.StudyResults) -> list[str]:
    """Markdown lines: success and encoder-gradient ratios per action weight, and the chosen lambda."""
    lines = ["## Action weight (latent P and PI, C = 20)", "",
             "Success at the last weight checkpoint, seed means of the averaged parameters (validation "
             "rollouts / test; the rule below reads the raw parameters' validation rollouts); the encoder "
             "gradient ratio is ||d reconstruction / d encoder|| : ||d action / d encoder|| (unweighted "
             "terms, seed means, at initialisation / after training).", "",
             "| method | normaliser floor | lambda | validation / test | gradient ratio initial / final |",
             "|---|---|---|---|---|"]
    table, ratios = weight_table(results.records["weight"]), gradient_ratios(results.records["weight"])
    for (method, weight, floor), cell in sorted(table.items(), key=lambda item: (item[0][2] == 0, item[0])):
        ratio = ratios.get((method, weight, floor), {})
        lines.append(f"| {methods.LABELS[method]} | {floor:g} | {weight:g} | {cell['validation']:.1f} / "
                     f"{cell['test']:.1f} | {ratio.get('initial', float('nan')):.1f} / "
                     f"{ratio.get('final', float('nan')):.1f} |")
    return lines + ["", f"Rule: highest mean validation success over both heads and {study.n_seeds} seeds, at the "
                    f"recipe's normaliser floor ({study.recipe.model.normalizer_std_floor:g}). "
                    f"**Chosen lambda = {results.action_weight:g}.**", ""]


def _curve_section(study: tss.StudySettings, results: ts.StudyResults, tolerance: float) -> list[str]:
    """Markdown lines: success against updates per method (averaged and raw parameters) and the budgets."""
    lines = ["## Success against updates", "", "| method | " + " | ".join(str(c) for c in study.checkpoints)
             + " | paper (100 %) |", "|---|" + "---|" * (len(study.checkpoints) + 1)]
    for average in (True, False):
        for method, (checkpoints, success) in mean_curves(results.records["curve"], average).items():
            lines.append(f"| {methods.LABELS[method]} ({'average' if average else 'raw'}) | " + " | ".join(
                f"{m:.1f} ± {s:.1f}" for m, s in zip(success.mean(0), success.std(0, ddof=1)))
                + f" | {paper_full_data()[method]:.1f} |")
    budgets = plateau_budgets(results.records["curve"], tolerance)
    return lines + ["", f"Budget: the first checkpoint within {tolerance:g} points of the plateau (the best "
                    "seed mean over the checkpoints): " + ", ".join(
                        f"{methods.LABELS[m]} {b['updates']} ({b['plateau']:.1f} %)" for m, b in budgets.items()) + ".", ""]


def _rules_section(results: ts.StudyResults) -> list[str]:
    """Markdown lines: mean test success of each checkpoint-selection rule per method."""
    lines = ["## Selection rules (mean test success)", ""]
    rules_table = selection_rules(results.records["curve"])
    names = [name for name in ("final", "final_average", "kept", "validation_rollouts",
                               "average_validation_rollouts", "best_test")
             if all(name in rules for rules in rules_table.values())]
    lines += ["| method | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for method, rules in rules_table.items():
        lines.append(f"| {methods.LABELS[method]} | " + " | ".join(f"{rules[name]:.1f}" for name in names) + " |")
    return lines + ["", "kept = the trainer's parameters (best validation loss; of the average where the run keeps "
                    "one); best_test peeks at the test episodes (a reference, not a rule)."]


def _variant_section(study: tss.StudySettings, results: ts.StudyResults) -> list[str]:
    """Markdown lines: each training variant's test success beside constant batch 16 at the same sequences."""
    lines = ["", "## Variants (test success, seed means)", "",
             "| method | variant | sequences seen | test | constant batch-16 at the same sequences |",
             "|---|---|---|---|---|"]
    curves = mean_curves(results.records["curve"], average=True) or mean_curves(results.records["curve"])
    groups: dict[tuple[str, str], list[dict]] = {}
    for record in results.records["variant"]:
        groups.setdefault((record["job"]["method"], _variant(dict(record["job"]["params"]))), []).append(record)
    for (method, variant), group in groups.items():
        batch = int(dict(group[0]["job"]["params"])["train.batch_size"])
        checkpoints, success = curves[method]
        last = group[0]["result"]["checkpoints"][-1]
        seen = last * batch
        reference = success.mean(0)[list(checkpoints * study.recipe.train.batch_size).index(seen)] \
            if seen in list(checkpoints * study.recipe.train.batch_size) else float("nan")
        final = [(r["result"]["ema_test_success_percent"] or r["result"]["test_success_percent"])[-1] for r in group]
        lines.append(f"| {methods.LABELS[method]} | {variant} | {seen} | {np.mean(final):.1f} | {reference:.1f} |")
    return lines


def _seconds_section(results: ts.StudyResults) -> list[str]:
    """Markdown lines: median milliseconds per update by method, batch size and precision."""
    seconds = {}
    for record in results.all_records():
        key = (record["job"]["method"], int(dict(record["job"]["params"])["train.batch_size"]),
               dict(record["job"]["params"])["train.precision"])
        seconds.setdefault(key, []).append(record["result"]["seconds_per_update"])
    lines = ["", "## Seconds per update (one thread)", "", "| method | batch | precision | ms per update |",
             "|---|---|---|---|"]
    for (method, batch, precision), values in sorted(seconds.items()):
        lines.append(f"| {methods.LABELS[method]} | {batch} | {precision} | {1000 * np.median(values):.1f} |")
    return lines


def convergence(ctx: RunContext, study: tss.StudySettings | None = None, progress: bool = True) -> StageOutput:
    """The ``convergence`` stage: run (or read) the study (the profile's, :func:`.study_settings.study_settings`:
    the paper profile's is the full profile's), write ``convergence.csv``, ``.png`` and ``.md``
    into ``ctx.figures_dir`` with provenance."""
    started = time.perf_counter()
    study = tss.study_settings(ctx.profile) if study is None else study
    return write_outputs(study, ts.run_study(study, ctx, progress=progress), ctx, started)


def write_outputs(study: tss.StudySettings, results: ts.StudyResults, ctx: RunContext,
                  started: float | None = None) -> StageOutput:
    """Write the study's three files (``convergence.csv``, ``.md``, ``.png``) into ``ctx.figures_dir``
    with provenance (wall time since ``started``, a ``time.perf_counter()`` value, if given)."""
    import matplotlib.pyplot as plt

    settings = study.recipe.as_params() | {
        "checkpoints": list(study.checkpoints), "n_seeds": study.n_seeds, "size_pool": study.size_pool,
        "n_demos_candidates": list(study.n_demos_candidates), "action_weights": list(study.action_weights),
        "chosen_n_demos": results.n_demos, "chosen_action_weight": results.action_weight}
    wall = None if started is None else time.perf_counter() - started
    files = [ctx.write_text(name, text, wall_time_s=wall, settings=settings)
             for name, text in (("convergence.csv", render_csv(curve_rows(results.all_records()))),
                                ("convergence.md", render_markdown(study, results)))]
    figure = plot_study(study, results)
    files.append(ctx.save_figure(figure, "convergence.png", wall_time_s=wall, settings=settings))
    plt.close(figure)
    return StageOutput(files, {ts.EXPERIMENT: results.all_records()})


def calibrated_values(results: ts.StudyResults, tolerance: float = 3.0) -> dict[str, Any]:
    """The study's choices as calibration entries: N, lambda and the per-method budgets (by
    :func:`plateau_budgets`, in the method registry's order)."""
    budgets = plateau_budgets(results.records["curve"], tolerance)
    return {"fetchpush.n_train_demos": int(results.n_demos), "fetchpush.action_weight": float(results.action_weight),
            "fetchpush.method_updates": tuple((name, int(budgets[name]["updates"])) for name in methods.METHODS
                                              if name in budgets)}


def calibrate(ctx: RunContext, path=None, allow_change: bool = False, study: tss.StudySettings | None = None,
              progress: bool = True, tolerance: float = 3.0):
    """Run (or read) the study and write its choices (:func:`calibrated_values`) into the
    calibration file at ``path`` (default the package's, :data:`.calibrated.CALIBRATION_PATH`),
    with their provenance. Refuses (ValueError) a value that differs from the file's unless
    ``allow_change`` (a changed N, lambda or budget re-keys every table job). Returns the path."""
    study = tss.study_settings(ctx.profile) if study is None else study
    results = ts.run_study(study, ctx, progress=progress)
    values = calibrated_values(results, tolerance)
    budgets = plateau_budgets(results.records["curve"], tolerance)
    common = {"profile": study.profile, "figure": "figures/convergence.md"}
    stages = {
        "fetchpush.n_train_demos": common | {
            "stage": "convergence (training study, latentpi_lite.experiments.fetchpush.study.choose_n_demos)",
            "rule": "the candidate N whose BC row (25/50/75/100 % of N) is nearest the paper's Table Ib BC row by RMS",
            "records": f"results/{study.profile}/{ts.EXPERIMENT} (size part)",
            "measured": {"rms_by_candidate": {str(n): d for n, d in results.n_demos_distances.items()}}},
        "fetchpush.action_weight": common | {
            "stage": "convergence (training study, latentpi_lite.experiments.fetchpush.study.choose_action_weight)",
            "rule": "highest mean validation-rollout success at the last weight checkpoint over latent P and PI "
                    f"and {study.n_seeds} seeds, at the recipe's normaliser floor",
            "records": f"results/{study.profile}/{ts.EXPERIMENT} (weight part)",
            "measured": {"validation_success_percent_by_lambda": {f"{w:g}": s for w, s in
                                                                  results.action_weight_scores.items()}}},
        "fetchpush.method_updates": common | {
            "stage": "convergence (training study, latentpi_lite.experiments.fetchpush.study_report.plateau_budgets)",
            "rule": f"per method, the first checkpoint whose seed mean (parameter average) is within {tolerance:g} "
                    "points of the method's best seed mean",
            "records": f"results/{study.profile}/{ts.EXPERIMENT} (curve part)",
            "measured": {"plateau_percent": {name: budget["plateau"] for name, budget in budgets.items()}}},
    }
    return calibrated.write_values(values, stages, path=path, allow_change=allow_change, command=ctx.command)
