"""The report's lines on FetchPush's setup: what its table numbers come from, from its settings.

Read by :func:`latentpi_lite.pipeline.report._setup_section`; each function returns one Markdown
bullet (``"* FetchPush: ..."``) built from a
:class:`~latentpi_lite.experiments.fetchpush.settings.FetchPushSettings`.
"""

from __future__ import annotations


def setup_text(fp) -> str:
    """The settings behind the FetchPush tables that differ from, or are missing in, the paper."""
    return (f"* FetchPush: {fp.data.n_train_demos} scripted-expert demonstrations = 100 % (the paper's were never "
            f"published; the number chosen by BC alone, docs/decisions.md 'Training study'), {fp.n_seeds} model "
            f"seeds per cell, {fp.budget_text()} by the training study's budget rule, in minibatches of "
            f"{fp.train.batch_size} at Adam learning rate "
            f"{fp.train.learning_rate:g} for every method"
            f"{f', parameters averaged (EMA {fp.train.ema_decay:g})' if fp.train.ema_decay else ''}, latent dim "
            f"{fp.model.latent_dim}, integral window W = {fp.model.integral_window}, observation normaliser std "
            f"floored at {fp.model.normalizer_std_floor:g}, {fp.evaluation.n_test_episodes} test episodes per "
            f"model and noise level, observation-noise grid {list(fp.evaluation.noise_levels)} (in units of each "
            f"informative channel's training std). Latent P / PI: the paper's ELBO with its action "
            f"likelihood weighted {fp.model.action_weight:g}"
            f"{' (a deviation: the paper weights every term 1; why: the training study)' if fp.model.action_weight != 1 else ''}"
            ", latent-KL "
            f"weight {fp.model.kl_latent_weight:g}; PI restarts its integrator window at skill switches "
            f"in training as at deployment ({fp.model.window_reset_in_training}); kept epoch by validation "
            f"{'action term' if fp.train.select_by == 'action' else '-ELBO'}.")


def history_text() -> str:
    """What changed since the first full-profile run, and why (one bullet)."""
    return ("* What changed since the first full-profile run (commit 2ed57fc: 400 demonstrations, 40 epochs, "
            "about 900 updates at a constant learning rate 3e-3, action weight 10, noise in metres on all 28 "
            "channels), and why: those models were under-trained and short of data, every method 25-60 points "
            "below the paper, BC included. The training study (`figures/convergence.md`) chose the number of "
            "demonstrations by BC alone, the action weight by validation rollouts (the reconstruction term's "
            "gradient on the encoder outweighs the action term's 56-86 times), a lower rate with parameter "
            "averaging (single checkpoints swung by up to 18 points) and each method's budget from its curve. "
            "The noise now goes only on channels that carry information, in units of their training std, on "
            "a grid calibrated on BC alone (one constant channel used to decide the robustness AUC); Table III "
            "and claim 6 are new.")


def settings_text() -> str:
    """Where the settings and the measurements behind them live (one bullet)."""
    return ("* Settings: `latentpi_lite.experiments.fetchpush.settings.FetchPushSettings` and "
            "`latentpi_lite.experiments.letters.settings.Fig2Settings`; the measurements behind them: "
            "`docs/decisions.md`, 'Experiments'.")
