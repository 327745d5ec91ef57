"""The method registry: one entry per compared method, the one place its name maps to anything.

A method's ``name`` (``"latent_pi"``) is what sweep jobs, result records and the report use; the
entry says which model head implements it
(:attr:`latentpi_lite.core.model_config.ModelConfig.head`), how tables, curves and pages label
it, which FetchPush model and training settings it reads (:attr:`Method.reads`: the only ones of
those its jobs' params hold, so changing a setting re-runs only the methods that read it), and it
builds the :class:`~latentpi_lite.core.model_config.ModelConfig` and
:class:`~latentpi_lite.core.train.TrainConfig` its jobs train with (:meth:`Method.model_config`,
:meth:`Method.train_config`).

============== ========= =========== ======================== ======================= =============================
name           head      label       paper row                C in Tables Ib / IIb    reads, besides every method's
============== ========= =========== ======================== ======================= =============================
``bc``         ``bc``    BC          BC                       none (no skills)        nothing
``mdn``        ``mdn``   MDN         MDN                      10                      the action std floor
``latent_p``   ``p``     latent P    Latent P controllers     20                      and the ELBO's settings
``latent_pi``  ``pi``    latent PI   Latent PI controllers    20                      and the integral window's
============== ========= =========== ======================== ======================= =============================
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Iterable

if TYPE_CHECKING:                       # for the annotations only: the registry itself imports no torch
    from latentpi_lite.core.model_config import ModelConfig
    from latentpi_lite.core.train import TrainConfig

#: The ModelConfig fields every method's jobs read: the observations and actions, the encoder (BC
#: regresses the action on its mean), the normaliser and the std floors. (``decoder_std_floor`` and
#: ``categorical_obs_dims`` shape only the latent heads' decoder; they stay in BC's and MDN's keys:
#: docs/decisions.md, 'Method registry builds the configs (issue 23, item 4)'.)
_EVERY_MODEL = ("obs_dim", "act_dim", "latent_dim", "encoder_hidden", "use_lstm", "lstm_hidden",
                "latent_std_floor", "decoder_std_floor", "normalizer_std_floor", "categorical_obs_dims")
#: The TrainConfig fields every method's jobs read (the seed and the device are the job's own).
_EVERY_TRAIN = ("learning_rate", "batch_size", "max_epochs", "max_updates", "patience", "val_fraction",
                "grad_clip_norm", "weight_decay", "precision", "schedule", "warmup_fraction", "ema_decay",
                "threads")
#: Read by the skill mixtures: the floor on each skill's action std.
_MIXTURE = ("model.action_std_floor",)
#: Read by the ELBO-trained latent heads: the decoder, the ELBO's samples and weights, and the
#: selection rule (BC's and MDN's whole loss is the action term, so both rules keep the same epoch).
_ELBO = ("model.decoder_hidden", "model.n_latent_samples", "model.kl_latent_weight", "model.action_weight",
         "train.select_by")
#: Read by the head with an integral window (latent PI): its length and its restarts in training.
_WINDOW = ("model.integral_window", "model.window_reset_in_training")

#: The value a ModelConfig field takes in the model of a method that does not read it, where the
#: settings' value would otherwise be computed with or shown: the paper's ELBO weight, and no window
#: restarts. A method's other unread fields keep the settings' values, which its head never uses.
NEUTRAL_MODEL = {"action_weight": 1.0, "window_reset_in_training": False}


def _reads(*groups: tuple[str, ...]) -> tuple[str, ...]:
    """The settings every method reads, then ``groups``' (dotted names)."""
    every = tuple(f"model.{name}" for name in _EVERY_MODEL) + tuple(f"train.{name}" for name in _EVERY_TRAIN)
    return every + tuple(name for group in groups for name in group)


@dataclass(frozen=True)
class Method:
    """One compared method."""

    name: str                         # job.method, the key of records, tables and the report
    head: str                         # ModelConfig.head that implements it: "bc", "mdn", "p", "pi"
    label: str                        # curve, legend and report label: "latent PI"
    paper_row: str                    # the paper's table row label, without its "(C)" suffix
    reported_n_skills: int | None     # the C at which the paper reports it in Tables Ib / IIb; None: no skills
    #: the FetchPush model and training settings its jobs read, as "model.<ModelConfig field>" and
    #: "train.<TrainConfig field>": of those two parts, the only ones in its jobs' params
    reads: tuple[str, ...]

    @property
    def has_skills(self) -> bool:
        """False for BC (one Gaussian head, ``n_skills`` is None in its jobs)."""
        return self.reported_n_skills is not None

    @property
    def has_encoder(self) -> bool:
        """True for the ELBO-trained latent heads (latent P, PI): an encoder maps observations to a
        latent state (what the training study's encoder-gradient probe measures)."""
        return set(_ELBO) <= set(self.reads)

    def model_config(self, model: ModelConfig, n_skills: int | None) -> ModelConfig:
        """The ModelConfig this method's jobs train: ``model`` (the settings' model) with the
        method's head and C (1 without skills, ``n_skills`` None), and :data:`NEUTRAL_MODEL`'s
        value in each of those fields the method does not read."""
        neutral = {name: value for name, value in NEUTRAL_MODEL.items() if f"model.{name}" not in self.reads}
        return dataclasses.replace(model, head=self.head, n_skills=1 if n_skills is None else n_skills, **neutral)

    def train_config(self, train: TrainConfig, seed: int) -> TrainConfig:
        """The TrainConfig this method's jobs train with: ``train`` (the settings') with the job's
        seed; the same trainer for every method (BC's and MDN's unread ``select_by`` keeps the
        settings' value: for their loss both rules keep the same epoch)."""
        return dataclasses.replace(train, seed=seed)


#: name -> Method, in the paper's row order (BC, MDN, latent P, latent PI).
METHODS: dict[str, Method] = {method.name: method for method in (
    Method("bc", "bc", "BC", "BC", None, _reads()),
    Method("mdn", "mdn", "MDN", "MDN", 10, _reads(_MIXTURE)),
    Method("latent_p", "p", "latent P", "Latent P controllers", 20, _reads(_MIXTURE, _ELBO)),
    Method("latent_pi", "pi", "latent PI", "Latent PI controllers", 20, _reads(_MIXTURE, _ELBO, _WINDOW)),
)}

#: name -> label, e.g. ``"latent_pi" -> "latent PI"`` (the report's and the curves' labels).
LABELS: dict[str, str] = {name: method.label for name, method in METHODS.items()}


def get(name: str) -> Method:
    """The entry of method ``name``; ValueError listing the known names otherwise."""
    if name not in METHODS:
        raise ValueError(f"method must be one of {sorted(METHODS)}, got {name!r}")
    return METHODS[name]


def by_head(head: str) -> Method:
    """The method a model head implements (``"pi"`` -> latent PI); ValueError otherwise."""
    for method in METHODS.values():
        if method.head == head:
            return method
    raise ValueError(f"head must be one of {sorted(m.head for m in METHODS.values())}, got {head!r}")


def heads(names: Iterable[str]) -> dict[str, str]:
    """``{name: head}`` for ``names``, in their order."""
    return {name: get(name).head for name in names}


def labels(names: Iterable[str]) -> dict[str, str]:
    """``{name: label}`` for ``names``, in their order."""
    return {name: get(name).label for name in names}
