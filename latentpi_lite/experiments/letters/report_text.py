"""The report's line on Fig. 2's setup (the letters), from its settings.

Read by :func:`latentpi_lite.pipeline.report._setup_section`; returns one Markdown bullet built from a
:class:`~latentpi_lite.experiments.letters.settings.Fig2Settings`.
"""

from __future__ import annotations


def setup_text(letters) -> str:
    """The settings behind Fig. 2's letters that differ from, or are missing in, the paper."""
    return (f"* Letters: one model for {', '.join(letters.letters)} conditioned on the letter, "
            f"{len(letters.seeds)} seeds per head, {letters.train.max_epochs} epochs, C = {letters.model.n_skills}, "
            f"W = {letters.model.integral_window}, latent dim {letters.model.latent_dim}; latent-KL weight "
            f"{letters.model.kl_latent_weight:g} and the letter decoded as a categorical (a deviation from the "
            f"paper's ELBO); observation-noise levels {list(letters.observation_levels)}, plant-noise "
            f"levels {list(letters.plant_levels)} (normalised units), {letters.n_rollouts} rollouts per "
            "letter and level.")
