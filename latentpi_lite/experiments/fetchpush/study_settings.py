"""The FetchPush training study's settings: its recipe, parts, grids and checkpoints, per profile.

:class:`StudySettings` says what the study trains and how it evaluates; its ``recipe`` is the
profile's FetchPush settings (:func:`~latentpi_lite.experiments.fetchpush.settings.sweep_settings`)
with :data:`RECIPE_CHANGES` and, outside the quick profile, :data:`PINNED`.
:func:`study_settings` resolves a profile. The jobs, rules and runs:
:mod:`latentpi_lite.experiments.fetchpush.study`. Why each value: docs/decisions.md, 'Training study'.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

from latentpi_lite import validate
from latentpi_lite.experiments.fetchpush import calibrated
from latentpi_lite.experiments.fetchpush import job as fj
from latentpi_lite.experiments.fetchpush import settings as fs
from latentpi_lite.experiments.profiles import PROFILES, replace_fields, resolve

PARTS = ("size", "weight", "curve", "variant")
#: The variant part: latent PI trained as in the curve part but for one change each, to
#: compare a schedule and a batch size with the constant-rate, batch-16 curves. ``cosine`` runs
#: ``max(checkpoints)`` planned updates and is evaluated at the end only (its intermediate
#: parameters are mid-decay); ``batch64_bf16`` takes 4x the sequences per update, evaluated after
#: the same numbers of training sequences as the curve checkpoints up to the last.
VARIANTS = {"cosine": {"train.schedule": "cosine", "train.warmup_fraction": 0.05},
            "batch64_bf16": {"train.batch_size": 64, "train.precision": "bf16"}}
DATA_FRACTIONS = (0.25, 0.50, 0.75, 1.00)

#: What the study's recipe changes in the profile's FetchPush settings: the learning rate the issue's
#: 1600-demonstration pilots used (BC 70 % at 1e-3 against 63 % at 3e-3), and a floor on the
#: observation normaliser's std of sqrt(1e-5) = 3.16 mm, the predecessor's BatchNorm variance eps:
#: six channels are below it (block and goal heights, the locked fingers and their velocities).
#: And an average of the parameters (EMA, decay 0.999 per update: about the last 1000 updates),
#: because at a constant rate BC's success swung by up to 18 points between checkpoints 4000
#: updates apart (first size-part runs; see docs/decisions.md).
#: The study evaluates clean episodes only, so the noise grid is pinned (it is in the jobs' params
#: through the recipe): recalibrating the tables' grid must not re-key the study's cached jobs.
RECIPE_CHANGES = {"train.learning_rate": 1e-3, "model.normalizer_std_floor": 0.00316, "train.ema_decay": 0.999}
#: And, outside the quick profile, the full profile's values when the study ran, pinned so that
#: setting the profiles from its results (their budget, N, lambda, grid) does not re-key its cached
#: jobs (every part sets N, lambda and the epochs itself; the study evaluates clean episodes only).
#: Kept in the package's calibration data as the study's pinned earlier recipe (entry
#: ``training_study.pinned``, :mod:`.calibrated`), which no calibration rewrites.
PINNED = calibrated.load().study_pinned_copy()
#: The weight part's second arm (the cause test): latent P at these lambdas without the floor.
CAUSE_CHANGES = {"model.normalizer_std_floor": 0.0}


def _counts(values: Any, what: str, minimum: int = 1) -> tuple[int, ...]:
    values = tuple(values)
    if not values or any(not validate.is_count(v, minimum) for v in values) or list(values) != sorted(set(values)):
        raise ValueError(f"{what} must be increasing ints >= {minimum}, got {values!r}")
    return tuple(int(v) for v in values)


@dataclass(frozen=True)
class StudySettings:
    """What the study trains and how it evaluates (the full profile's values; why: docs/decisions.md,
    'Training study').

    ``recipe``: the FetchPush settings every model starts from (model, optimiser, evaluation); the
    study sets ``data.n_train_demos`` (``size_pool`` in the size part, the chosen N after it),
    ``model.action_weight`` (the weight part's grid, then the chosen one) and the epochs (enough
    for ``max(checkpoints)`` updates, no early stopping).
    """

    recipe: fs.FetchPushSettings = dataclasses.field(
        default_factory=lambda: fs.sweep_settings("full", RECIPE_CHANGES | PINNED))
    checkpoints: tuple[int, ...] = (1000, 2000, 4000, 6000, 8000, 12000)
    size_checkpoints: tuple[int, ...] = (1000, 2000, 4000, 8000, 12000, 16000)
    weight_checkpoints: tuple[int, ...] = (2000, 4000, 8000)
    variant_updates: int = 12000                          # the variants' budget, in batch-16 updates
    n_seeds: int = 3
    n_validation_rollouts: int = 50
    size_pool: int = 3200                                  # BC's sizes are nested subsets of these
    size_seeds: int = 2
    n_demos_candidates: tuple[int, ...] = (1600, 3200)
    action_weights: tuple[float, ...] = (1.0, 10.0, 100.0)
    cause_action_weights: tuple[float, ...] = (10.0,)              # CAUSE_CHANGES arm
    profile: str = "full"

    def __post_init__(self) -> None:
        if not isinstance(self.recipe, fs.FetchPushSettings):
            raise ValueError(f"StudySettings.recipe must be FetchPushSettings, got {self.recipe!r}")
        object.__setattr__(self, "checkpoints", _counts(self.checkpoints, "checkpoints"))
        object.__setattr__(self, "weight_checkpoints", _counts(self.weight_checkpoints, "weight_checkpoints"))
        object.__setattr__(self, "size_checkpoints", _counts(self.size_checkpoints, "size_checkpoints"))
        object.__setattr__(self, "n_demos_candidates", _counts(self.n_demos_candidates, "n_demos_candidates"))
        for name in ("n_seeds", "size_seeds", "n_validation_rollouts", "size_pool", "variant_updates"):
            value = getattr(self, name)
            if not validate.is_count(value):
                raise ValueError(f"StudySettings.{name} must be an int >= 1, got {value!r}")
        if max(self.n_demos_candidates) > self.size_pool:
            raise ValueError(f"n_demos_candidates {self.n_demos_candidates} exceed size_pool={self.size_pool}")
        for name in ("action_weights", "cause_action_weights"):
            weights = tuple(float(w) for w in getattr(self, name))
            if any(not math.isfinite(w) or w <= 0 for w in weights) or (not weights and name == "action_weights"):
                raise ValueError(f"{name} must be positive numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, weights)
        if self.cause_action_weights and all(getattr(self.recipe.model, name.split(".", 1)[1]) == value
                                             for name, value in CAUSE_CHANGES.items()):
            raise ValueError(f"the recipe already has {CAUSE_CHANGES}: the cause arm would repeat it "
                             "(set cause_action_weights=())")
        if self.profile not in PROFILES:
            raise ValueError(f"StudySettings.profile must be one of {PROFILES}, got {self.profile!r}")

    def sizes(self) -> tuple[int, ...]:
        """BC's training-set sizes: every candidate N at every data fraction, increasing."""
        return tuple(sorted({fj.n_episodes_for_fraction(f, n) for n in self.n_demos_candidates
                             for f in DATA_FRACTIONS}))

    def part_recipe(self, part: str, n_demos: int | None = None, action_weight: float | None = None,
                    variant: str | None = None, cause: bool = False) -> fs.FetchPushSettings:
        """The FetchPush settings of one part's jobs (``n_demos`` / ``action_weight``: the choices;
        ``variant``: a key of :data:`VARIANTS`, variant part only)."""
        if part not in PARTS:
            raise ValueError(f"part must be one of {PARTS}, got {part!r}")
        changes: dict[str, Any] = {"data.n_train_demos": self.size_pool if part == "size" else int(n_demos)}
        if action_weight is not None:
            changes["model.action_weight"] = float(action_weight)
        if (part == "variant") != (variant is not None):
            raise ValueError(f"a variant ({sorted(VARIANTS)}) is needed by, and only by, the variant part")
        if variant is not None:
            changes |= VARIANTS[variant]
        if cause:
            changes |= CAUSE_CHANGES
        return replace_fields(self.recipe, changes)

    def checkpoints_of(self, part: str, variant: str | None = None) -> tuple[int, ...]:
        """The update counts a part's jobs are evaluated after (in their own batch size's updates)."""
        if part == "variant":
            if variant == "cosine":
                return (self.variant_updates,)
            scale = VARIANTS[variant]["train.batch_size"] // self.recipe.train.batch_size
            return tuple(sorted({max(1, c // scale) for c in self.checkpoints if c <= self.variant_updates}))
        return {"weight": self.weight_checkpoints, "size": self.size_checkpoints}.get(part, self.checkpoints)


#: Per profile, the fields that differ from the full profile. Quick: a few updates on the quick
#: recipe's 8 demonstrations, every part and rule exercised.
OVERRIDES = {
    "quick": {"profile": "quick", "checkpoints": (1, 2, 4), "weight_checkpoints": (1, 2), "n_seeds": 2,
              "size_checkpoints": (1, 2), "size_seeds": 2, "variant_updates": 4,
              "n_validation_rollouts": 2, "size_pool": 8, "n_demos_candidates": (4, 8),
              "action_weights": (10.0, 100.0), "cause_action_weights": (10.0,)},
    "full": {},
}


def study_settings(profile: str, overrides: dict[str, Any] | None = None) -> StudySettings:
    """The study's settings for ``profile``: its recipe is the profile's FetchPush settings with
    :data:`RECIPE_CHANGES` (and :data:`PINNED` outside quick). The study sizes both the full and
    the paper profile, so ``"paper"`` gets the full profile's study (and
    :func:`~latentpi_lite.experiments.fetchpush.study.run_study` runs it under that profile)."""
    profile = "full" if profile == "paper" else profile
    base = StudySettings(recipe=fs.sweep_settings(profile, RECIPE_CHANGES | ({} if profile == "quick" else PINNED)))
    return replace_fields(resolve(base, OVERRIDES, profile), overrides or {})
