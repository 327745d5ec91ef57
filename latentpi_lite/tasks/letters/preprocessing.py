"""Letter samples made model-ready: positions, actions, masks, normalisation, and the split.

:func:`to_padded_sequences` turns a :class:`~latentpi_lite.tasks.letters.reading.LetterDataset`
into :class:`LetterSequences`; :func:`train_validation_split` splits them. Its choices:

* **State = cumulative sum of all three channels**, ``position_t = sum_{s<=t} v_s``, in the
  file's normalised units. This is the paper's literal "each trajectory state is represented in
  3D Cartesian space": x, y and the (normalised) pen-tip force, which the cumulative sum also
  recovers because the force was differentiated like the coordinates. Every sample in the labelled
  half starts with at least 3 all-zero velocity samples, so ``position_0 = 0``: all letters
  start at the origin.
* **Action at t = displacement to the next state**, ``a_t = position_{t+1} - position_t``
  (``= v_{t+1}``). The last valid step of a sequence has no next state: ``mask`` marks valid
  states, ``action_mask`` the steps that have an action (``mask`` without the last valid step).
* **Padding** to the longest sequence (or ``pad_to``) with zeros in every array; read padded
  entries only through the masks.
* **Normalisation** (``normalise=True``, as the predecessor did for actions): per-channel
  min-max to [-1, 1] of the actions over the valid action steps, and likewise of the positions
  fed to the model as observations. Each is an invertible :class:`AffineScale` stored on the
  :class:`LetterSequences` (``action_scale``, ``position_scale``, ``to_dict``/``from_dict`` for
  checkpoints), so rollouts map policy outputs back to data units. ``positions`` itself always
  stays in data units. Pass a fitted scale to apply a training set's scale to other data.
  Normalising the positions too departs from the predecessor (actions only): their raw range
  would saturate tanh layers (the numbers: docs/decisions.md, 'Tasks'). Min-max
  is not centred on 0, so "no motion" is not 0 in normalised action units (the heads' biases
  absorb this; always map back with ``action_scale.denormalise``).
* **Observation** = normalised position (3) + optionally a one-hot of the letter
  (``n_letters`` of the data set after :meth:`LetterDataset.select`; 20 for all letters, which is
  the predecessor's 23-D observation).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from latentpi_lite.tasks.letters.reading import LetterDataset
from latentpi_lite import validate


@dataclass(frozen=True, eq=False)
class AffineScale:
    """An invertible per-channel map ``normalised = (x - center) / half_range`` on the last axis.

    ``center, half_range: (C,)``. :meth:`fit_min_max` maps each channel's [min, max] to [-1, 1];
    a constant channel gets ``half_range = 1`` (only shifted), so the map stays invertible.
    """

    center: np.ndarray
    half_range: np.ndarray

    def __post_init__(self) -> None:
        center = np.asarray(self.center, dtype=np.float64)
        half_range = np.asarray(self.half_range, dtype=np.float64)
        if center.ndim != 1 or half_range.shape != center.shape:
            raise ValueError(f"center {center.shape} and half_range {half_range.shape} must both be (C,)")
        if not (np.all(np.isfinite(center)) and np.all(np.isfinite(half_range)) and np.all(half_range > 0)):
            raise ValueError(f"need finite center and positive half_range, got {center}, {half_range}")
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "half_range", half_range)

    @classmethod
    def identity(cls, n_channels: int) -> AffineScale:
        return cls(np.zeros(n_channels), np.ones(n_channels))

    @classmethod
    def fit_min_max(cls, values: np.ndarray) -> AffineScale:
        """Fit to ``values: (M, C)`` (the valid entries only) so each channel spans [-1, 1]."""
        values = np.asarray(values, dtype=np.float64)
        if values.ndim != 2 or values.shape[0] == 0:
            raise ValueError(f"fit_min_max needs values of shape (M >= 1, C), got {values.shape}")
        low, high = values.min(axis=0), values.max(axis=0)
        half_range = (high - low) / 2
        return cls((high + low) / 2, np.where(half_range > 0, half_range, 1.0))

    def _check(self, values: np.ndarray) -> np.ndarray:
        values = np.asarray(values, dtype=np.float64)
        if values.shape[-1:] != self.center.shape:
            raise ValueError(f"last axis of {values.shape} should have {self.center.shape[0]} channels")
        return values

    def normalise(self, values: np.ndarray) -> np.ndarray:
        """``values: (..., C)`` in data units -> normalised units."""
        return (self._check(values) - self.center) / self.half_range

    def denormalise(self, values: np.ndarray) -> np.ndarray:
        """``values: (..., C)`` in normalised units -> data units."""
        return self._check(values) * self.half_range + self.center

    def to_dict(self) -> dict[str, list[float]]:
        """JSON-able form, for checkpoints and provenance."""
        return {"center": self.center.tolist(), "half_range": self.half_range.tolist()}

    @classmethod
    def from_dict(cls, record: dict[str, Sequence[float]]) -> AffineScale:
        return cls(np.asarray(record["center"]), np.asarray(record["half_range"]))


@dataclass(frozen=True, eq=False)
class LetterSequences:
    """Padded, model-ready letter sequences (built by :func:`to_padded_sequences`).

    ============== ============================ ====================================================
    field          shape                        meaning
    ============== ============================ ====================================================
    positions      ``(N, T_max, 3)``            cumulative sums of the velocities, data units
    observations   ``(N, T_max, 3 [+ K])``      ``position_scale.normalise(positions)`` [+ one-hot]
    actions        ``(N, T_max, 3)``            ``positions[t+1] - positions[t]`` through
                                                ``action_scale.normalise``
    mask           ``(N, T_max)`` bool          ``t < lengths``: valid states
    action_mask    ``(N, T_max)`` bool          ``t < lengths - 1``: steps that have an action;
                                                use it for the action loss
    lengths        ``(N,)`` int64               valid steps per sequence
    labels         ``(N,)`` int64               index into ``letter_key``
    sample_ids     ``(N,)`` int64               index of each sample in the source file
    letter_key     tuple of K str               the letters of the one-hot, in order
    action_scale   AffineScale (3 channels)     normalised <-> data units of actions
    position_scale AffineScale (3 channels)     normalised <-> data units of positions
    one_hot        bool                         whether observations carry the one-hot
    source, sha256 str                          the data file, for provenance
    ============== ============================ ====================================================

    All arrays are float64 (bool/int64 where said); padded entries are 0 everywhere.
    """

    positions: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    mask: np.ndarray
    action_mask: np.ndarray
    lengths: np.ndarray
    labels: np.ndarray
    sample_ids: np.ndarray
    letter_key: tuple[str, ...]
    action_scale: AffineScale
    position_scale: AffineScale
    one_hot: bool
    source: str = ""
    sha256: str = ""
    _array_fields: ClassVar[tuple[str, ...]] = (
        "positions", "observations", "actions", "mask", "action_mask", "lengths", "labels",
        "sample_ids")

    def __len__(self) -> int:
        return self.positions.shape[0]

    @property
    def max_length(self) -> int:
        return self.positions.shape[1]

    @property
    def obs_dim(self) -> int:
        return self.observations.shape[2]

    def subset(self, indices: Sequence[int] | np.ndarray) -> LetterSequences:
        """The sequences at ``indices`` (e.g. one side of :func:`train_validation_split`).

        Keeps ``T_max`` and both scales, so train and validation parts stay comparable.
        """
        indices = np.asarray(indices, dtype=np.int64).reshape(-1)
        if indices.size and (indices.min() < 0 or indices.max() >= len(self)):
            raise ValueError(f"indices span {indices.min()}..{indices.max()}, need 0..{len(self) - 1}")
        return replace(self, **{name: getattr(self, name)[indices] for name in self._array_fields})


def to_padded_sequences(dataset: LetterDataset, letters: Iterable[str] | None = None, *,
                        normalise: bool = True, one_hot: bool = True,
                        action_scale: AffineScale | None = None,
                        position_scale: AffineScale | None = None,
                        pad_to: int | None = None) -> LetterSequences:
    """Positions, observations, actions and masks for the models (choices: this module's docstring).

    ``letters`` first restricts ``dataset`` (:meth:`LetterDataset.select`); the one-hot then has
    one entry per selected letter. With ``normalise``, scales not given are fitted (min-max to
    [-1, 1] per channel, on the valid steps of these sequences); pass a training set's
    ``action_scale`` / ``position_scale`` to use them instead. Without ``normalise`` both scales
    are the identity (and passing one is an error). ``pad_to`` pads to a fixed ``T_max``
    (default: the longest sequence).
    """
    if letters is not None:
        dataset = dataset.select(letters)
    if len(dataset) == 0:
        raise ValueError(f"no samples to pad in {dataset.source}")
    if not normalise and (action_scale is not None or position_scale is not None):
        raise ValueError("normalise=False uses identity scales; do not pass action_scale/position_scale")
    lengths = dataset.lengths
    max_length = int(lengths.max()) if pad_to is None else int(pad_to)
    if max_length < lengths.max():
        raise ValueError(f"pad_to={pad_to} is shorter than the longest sequence ({lengths.max()} steps)")
    steps = np.arange(max_length)
    mask = steps[None, :] < lengths[:, None]                                 # (N, T_max)
    action_mask = steps[None, :] < (lengths - 1)[:, None]                    # (N, T_max)
    positions, actions = _positions_and_actions(dataset, max_length, mask, action_mask)
    action_scale, position_scale = _scales(normalise, action_scale, position_scale, positions, actions,
                                           mask, action_mask)
    return LetterSequences(
        positions=positions, observations=_observations(dataset, positions, mask, position_scale, one_hot),
        actions=np.where(action_mask[..., None], action_scale.normalise(actions), 0.0), mask=mask,
        action_mask=action_mask, lengths=lengths, labels=dataset.labels.copy(),
        sample_ids=dataset.sample_ids.copy(), letter_key=dataset.letter_key,
        action_scale=action_scale, position_scale=position_scale, one_hot=one_hot,
        source=dataset.source, sha256=dataset.sha256,
    )


def _positions_and_actions(dataset: LetterDataset, max_length: int, mask: np.ndarray,
                           action_mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(positions, actions)``, each ``(N, T_max, 3)`` in data units: the cumulative sums of the
    samples' velocities and their next-step displacements, zero outside ``mask`` (states) and
    ``action_mask`` (steps with an action), both ``(N, T_max)``."""
    velocities = np.zeros((len(dataset), max_length, 3))
    for index, sample in enumerate(dataset.velocities):                      # padding only
        velocities[index, : sample.shape[0]] = sample
    # Zero padded velocities keep the cumulative sum flat after the end, so its differences are
    # exactly the displacements on valid steps; padding is zeroed below.
    positions = np.cumsum(velocities, axis=1)                                # (N, T_max, 3)
    actions = np.zeros_like(positions)
    actions[:, :-1] = positions[:, 1:] - positions[:, :-1]
    return np.where(mask[..., None], positions, 0.0), np.where(action_mask[..., None], actions, 0.0)


def _scales(normalise: bool, action_scale: AffineScale | None, position_scale: AffineScale | None,
            positions: np.ndarray, actions: np.ndarray, mask: np.ndarray, action_mask: np.ndarray
            ) -> tuple[AffineScale, AffineScale]:
    """``(action_scale, position_scale)``: the given ones, the ones not given fitted min-max on the
    valid steps of ``actions`` / ``positions (N, T_max, 3)``, or both the identity without
    ``normalise``; ValueError unless each has 3 channels."""
    if normalise:
        if action_scale is None:
            if not action_mask.any():
                raise ValueError("no valid action steps to fit action_scale on")
            action_scale = AffineScale.fit_min_max(actions[action_mask])
        if position_scale is None:
            position_scale = AffineScale.fit_min_max(positions[mask])
    else:
        action_scale = AffineScale.identity(3)
        position_scale = AffineScale.identity(3)
    for name, scale in (("action_scale", action_scale), ("position_scale", position_scale)):
        if scale.center.shape != (3,):
            raise ValueError(f"{name} has {scale.center.shape[0]} channels, expected 3")
    return action_scale, position_scale


def _observations(dataset: LetterDataset, positions: np.ndarray, mask: np.ndarray,
                  position_scale: AffineScale, one_hot: bool) -> np.ndarray:
    """What the model sees, ``(N, T_max, 3 [+ K])``: the normalised positions, then (with
    ``one_hot``) each sample's letter as a one-hot over ``dataset.letter_key``; zero on padding."""
    state = np.where(mask[..., None], position_scale.normalise(positions), 0.0)
    if not one_hot:
        return state
    letter_code = np.eye(len(dataset.letter_key))[dataset.labels]         # (N, K)
    letter_code = np.where(mask[..., None], letter_code[:, None, :], 0.0)  # (N, T_max, K)
    return np.concatenate([state, letter_code], axis=-1)


def train_validation_split(n: int, validation_fraction: float, seed: int, *,
                           labels: Sequence[int] | np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic split of ``range(n)`` into sorted ``(train_indices, validation_indices)``.

    ``round(n * validation_fraction)`` (Python's round, halves to even) indices go to
    validation, drawn by a ``numpy.random.default_rng(seed)`` permutation (same seed -> same
    split). With ``labels: (n,)``
    the split is stratified: each label contributes ``round(count * validation_fraction)``. (The
    predecessor held out its first 100 trajectories; a seeded random split avoids depending on
    the file's order.)
    """
    validate.check_count(n, "n", 1)
    if not 0.0 <= float(validation_fraction) < 1.0:
        raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction!r}")
    if not validate.is_int(seed) or seed < 0:
        raise ValueError(f"seed must be a non-negative int, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    if labels is None:
        groups = [np.arange(n)]
    else:
        labels = np.asarray(labels)
        if labels.shape != (n,):
            raise ValueError(f"labels has shape {labels.shape}, expected ({n},)")
        groups = [np.flatnonzero(labels == value) for value in np.unique(labels)]
    validation = []
    for members in groups:
        n_validation = int(round(len(members) * float(validation_fraction)))
        validation.append(rng.permutation(members)[:n_validation])
    validation_indices = np.sort(np.concatenate(validation)).astype(np.int64)
    train_indices = np.setdiff1d(np.arange(n), validation_indices).astype(np.int64)
    return train_indices, validation_indices
