"""Training a letter model and keeping the parameters that write best: the selection rule of Fig. 2.

:func:`fit_letter_model` trains with :meth:`~latentpi_lite.core.train.Trainer.fit`, copying the
parameters every ``snapshot_every_epochs`` epochs (``Trainer.fit(..., snapshots=...)``). With
``selection="rollout"`` it then writes every letter once, noise-free, with each copy (and with the
trainer's own pick, best validation -ELBO) and keeps the copy whose letters are closest to the
model's *validation* sequences (the trainer's held-out split, never trained on):

1. fewest letters that a 1-nearest-neighbour classifier over the validation sequences
   (:class:`~latentpi_lite.tasks.letters.legibility.LetterClassifier`) reads as another letter, then
2. the lowest mean over letters of the shape error (data units) to the nearest validation
   sample of that letter; ties go to the earlier copy.

Why rollouts and not the validation ELBO: the ELBO keeps improving while the closed-loop letters
swing between legible and not from one copy to the next (the numbers: docs/decisions.md, 'Letters:
training and legibility'). ``selection="trainer"`` keeps the trainer's pick (``TrainConfig.select_by``).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from latentpi_lite import validate
from latentpi_lite.core.model_config import ModelConfig
from latentpi_lite.core.train import TrainConfig, Trainer
from latentpi_lite.tasks.letters import (
    legibility as letters_legibility, preprocessing as letters_prep, rollouts as letters_rollouts
)

SELECTIONS = ("rollout", "trainer")


def noise_free_letters(policy, sequences: letters_prep.LetterSequences,
                       letter_names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
    """``{letter: positions (T_letter, 3)}``: each letter written once without noise by ``policy``
    (a :class:`~latentpi_lite.core.policy.SkillPolicy`), for the letter's length in the data."""
    letter_names = sequences.letter_key if letter_names is None else tuple(letter_names)
    written = {}
    for letter in letter_names:
        n_steps = int(sequences.lengths[sequences.labels == sequences.letter_key.index(letter)].max())
        rollouts = letters_rollouts.rollout_letter(policy, sequences, letter, n_steps, n_rollouts=1, seed=0)
        written[letter] = rollouts.positions[0]
    return written


def writing_score(written: dict[str, np.ndarray], judge: letters_legibility.LetterClassifier) -> dict[str, Any]:
    """How ``written`` (:func:`noise_free_letters`) reads to ``judge``: ``n_misread`` (letters it
    classifies as another letter), ``shape_error`` per letter and their ``mean`` (data units), over
    the letters the judge has references for."""
    names = [letter for letter in written if letter in set(judge.letters)]
    if not names:
        raise ValueError(f"the judge has no references of the written letters {sorted(written)}")
    paths = [written[letter] for letter in names]
    read, _ = judge.classify(paths)
    errors = judge.shape_error(paths, names)
    return {"n_misread": int(np.sum(read != np.array(names))),
            "shape_error": {letter: float(e) for letter, e in zip(names, errors)},
            "mean_shape_error": float(errors.mean()), "read_as": dict(zip(names, read.tolist()))}


def fit_letter_model(model_config: ModelConfig, train_config: TrainConfig,
                     sequences: letters_prep.LetterSequences, *, selection: str = "rollout",
                     snapshot_every_epochs: int = 10, reset_window_on_switch: bool = True) -> Trainer:
    """Train on every sequence (``Trainer.fit(observations, actions, action_mask)``) and keep the
    parameters ``selection`` picks (module docstring), deployed with ``reset_window_on_switch``.

    Returns the :class:`Trainer` holding the kept parameters; ``trainer.selection`` records the
    rule, the kept copy (``kept_updates``: an update count, or ``"trainer"``) and every copy's score.
    """
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {SELECTIONS}, got {selection!r}")
    if not validate.is_int(snapshot_every_epochs) \
            or snapshot_every_epochs < 1:
        raise ValueError(f"snapshot_every_epochs must be an int >= 1, got {snapshot_every_epochs!r}")
    trainer = Trainer(model_config, train_config)
    n_val = 0 if train_config.val_fraction == 0 or len(sequences) < 2 else max(
        1, round(train_config.val_fraction * len(sequences)))
    per_epoch = math.ceil((len(sequences) - n_val) / train_config.batch_size)
    counts = [per_epoch * epoch for epoch in range(snapshot_every_epochs, train_config.max_epochs + 1,
                                                   snapshot_every_epochs)] if selection == "rollout" else []
    trainer.fit(sequences.observations, sequences.actions, sequences.action_mask, snapshots=counts)
    trainer.selection = {"rule": selection, "kept_updates": "trainer", "candidates": [],
                         "snapshot_every_epochs": snapshot_every_epochs, "updates_per_epoch": per_epoch}
    if selection == "trainer" or not trainer.history.val_indices:
        return trainer
    started = time.perf_counter()
    judge = letters_legibility.LetterClassifier.from_sequences(sequences, trainer.history.val_indices)
    trainer_pick = {name: tensor.clone() for name, tensor in trainer.model.state_dict().items()}
    candidates = [("trainer", trainer_pick)] + sorted(trainer.snapshots.items())
    scored = []
    for kept, state in candidates:
        trainer.model.load_state_dict(state)
        trainer.model.eval()
        score = writing_score(noise_free_letters(trainer.policy(reset_window_on_switch), sequences), judge)
        scored.append({"updates": kept, **score})
    best = min(range(len(scored)), key=lambda i: (scored[i]["n_misread"], scored[i]["mean_shape_error"],
                                                  i != 0, i))
    trainer.model.load_state_dict(candidates[best][1])
    trainer.model.eval()
    trainer.selection.update(kept_updates=candidates[best][0], candidates=scored,
                             selection_s=round(time.perf_counter() - started, 3))
    trainer.snapshots = {}                      # the copies are not needed any more
    return trainer
