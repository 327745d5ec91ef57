"""Is a written letter legible? A 1-nearest-neighbour classifier and a shape error on pen paths.

Both work on the pen's x-y path only (the third state channel, pen force, is not ink), in the
data's position units (the cumulative sum of the file's velocities). A path ``(T, C >= 2)`` is

1. **resampled in time** to :data:`N_POINTS` points, linearly, equally spaced over its valid
   steps (rows after the first NaN row are padding and dropped), so letters of different
   lengths compare point by point;
2. **centred** (its mean point subtracted): where on the table a letter is written is not its shape;
3. for the classifier only, **scale-normalised**: divided by its RMS radius
   ``sqrt(mean_k |p_k|^2)`` after centring, so a letter written smaller is still that letter.

:class:`LetterClassifier` keeps the reference samples (step 1-2 done) and their letters.
``classify(paths)`` gives each path the letter of the reference whose normalised shape is
nearest (mean point-to-point distance, step 3); ``shape_error(paths, letters)`` is the mean
point-to-point distance, in data units, from each centred path to the nearest centred reference
sample *of the intended letter* (alignment = translation only, so a letter of the wrong size
pays for it). :func:`validated_classifier` builds one on a stratified part of the data and
measures its accuracy and the data's own shape errors on the rest (the classifier's held-out
check: what "legible" can mean is bounded by how well it sorts real letters).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from latentpi_lite.tasks.letters.preprocessing import LetterSequences, train_validation_split
from latentpi_lite import validate

N_POINTS = 64                   # points per resampled path: ~3 data steps apart for a 200-step letter
HELD_OUT_FRACTION = 0.25        # share of each letter's samples that validates the classifier
HELD_OUT_SEED = 0               # seeds that split (a fixed split: every model is judged alike)


def resample_path(path: Any, n_points: int = N_POINTS) -> np.ndarray:
    """``path (T, C >= 2)`` -> ``(n_points, 2)``: its x-y channels, linearly resampled at
    ``n_points`` equally spaced times over the valid steps (up to the first row holding a NaN)."""
    path = np.asarray(path, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] < 2:
        raise ValueError(f"path must have shape (T, C >= 2), got {path.shape}")
    validate.check_count(n_points, "n_points", 2)
    xy = path[:, :2]
    invalid = np.flatnonzero(~np.all(np.isfinite(xy), axis=1))
    n_valid = int(invalid[0]) if invalid.size else len(xy)
    if n_valid < 2:
        raise ValueError(f"path has {n_valid} valid steps before its padding; a shape needs >= 2")
    steps = np.arange(n_valid)
    times = np.linspace(0.0, n_valid - 1, n_points)
    return np.stack([np.interp(times, steps, xy[:n_valid, channel]) for channel in range(2)], axis=1)


def centred(points: np.ndarray) -> np.ndarray:
    """``points (..., K, 2)`` less their mean point (per path)."""
    return points - points.mean(axis=-2, keepdims=True)


def rms_radius(points: np.ndarray) -> np.ndarray:
    """``points (..., K, 2)`` -> ``(...)``: ``sqrt(mean_k |p_k - mean|^2)``, the path's size (data units)."""
    return np.sqrt((centred(points) ** 2).sum(axis=-1).mean(axis=-1))


def normalised_shape(points: np.ndarray) -> np.ndarray:
    """``points (..., K, 2)`` centred and divided by their :func:`rms_radius` (a path that never
    moved stays all zeros)."""
    radius = rms_radius(points)[..., None, None]
    return centred(points) / np.where(radius > 0, radius, 1.0)


def _mean_point_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a (B, K, 2)``, ``b (M, K, 2)`` -> ``(B, M)``: mean over the K points of ``|a_k - b_k|``."""
    return np.linalg.norm(a[:, None] - b[None], axis=-1).mean(axis=-1)


def resample_paths(paths: Sequence[Any] | np.ndarray, n_points: int = N_POINTS) -> np.ndarray:
    """Each of ``paths`` (a ``(B, T, C)`` array, NaN-padded, or a list of ``(T_i, C)``) through
    :func:`resample_path` -> ``(B, n_points, 2)``."""
    return np.stack([resample_path(path, n_points) for path in paths])


def sequence_paths(sequences: LetterSequences, indices: Any = None) -> list[np.ndarray]:
    """The data's pen paths ``[(T_i, 3), ...]`` (valid steps only) for ``indices`` (default all)."""
    indices = np.arange(len(sequences)) if indices is None else np.asarray(indices, dtype=np.int64)
    return [sequences.positions[index, :sequences.lengths[index]] for index in indices]


@dataclass(frozen=True, eq=False)
class LetterClassifier:
    """1-nearest-neighbour letter classifier over reference pen paths (module docstring).

    ============ ================== =====================================================
    field        shape              meaning
    ============ ================== =====================================================
    references   ``(M, K, 2)``      reference paths, resampled and centred, data units
    letters      ``(M,)`` str       each reference's letter
    sample_ids   ``(M,)`` int64     the references' rows in the data (provenance)
    ============ ================== =====================================================
    """

    references: np.ndarray
    letters: np.ndarray
    sample_ids: np.ndarray

    def __post_init__(self) -> None:
        references = np.asarray(self.references, dtype=np.float64)
        if references.ndim != 3 or references.shape[2] != 2 or len(references) == 0:
            raise ValueError(f"references must have shape (M >= 1, K, 2), got {references.shape}")
        if np.shape(self.letters) != (len(references),) or np.shape(self.sample_ids) != (len(references),):
            raise ValueError(f"letters {np.shape(self.letters)} and sample_ids {np.shape(self.sample_ids)} "
                             f"must both be ({len(references)},)")
        object.__setattr__(self, "references", centred(references))
        object.__setattr__(self, "letters", np.asarray(self.letters, dtype=str))
        object.__setattr__(self, "sample_ids", np.asarray(self.sample_ids, dtype=np.int64))
        object.__setattr__(self, "_shapes", normalised_shape(self.references))

    @property
    def n_points(self) -> int:
        return self.references.shape[1]

    @classmethod
    def from_sequences(cls, sequences: LetterSequences, indices: Any = None,
                       n_points: int = N_POINTS) -> "LetterClassifier":
        """References = the data's samples ``indices`` (default all)."""
        indices = np.arange(len(sequences)) if indices is None else np.asarray(indices, dtype=np.int64)
        return cls(references=resample_paths(sequence_paths(sequences, indices), n_points),
                   letters=np.array([sequences.letter_key[label] for label in sequences.labels[indices]]),
                   sample_ids=sequences.sample_ids[indices])

    def classify(self, paths: Sequence[Any] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``paths (B, T, C)`` (NaN-padded) -> ``(letters (B,) str, distance (B,))``: the letter of
        the nearest reference by normalised shape, and that distance (in RMS radii)."""
        shapes = normalised_shape(resample_paths(paths, self.n_points))
        distances = _mean_point_distance(shapes, self._shapes)
        nearest = distances.argmin(axis=1)
        return self.letters[nearest], distances[np.arange(len(shapes)), nearest]

    def shape_error(self, paths: Sequence[Any] | np.ndarray, letters: Sequence[str]) -> np.ndarray:
        """``(B,)`` data units: mean point distance from each centred path to the nearest centred
        reference of its intended letter ``letters[b]``."""
        points = centred(resample_paths(paths, self.n_points))
        letters = np.asarray(letters, dtype=str)
        if letters.shape != (len(points),):
            raise ValueError(f"letters must have shape ({len(points)},), got {letters.shape}")
        errors = np.empty(len(points))
        for letter in np.unique(letters):
            members = self.letters == letter
            if not members.any():
                raise ValueError(f"no reference samples of letter {letter!r} (have {sorted(set(self.letters))})")
            rows = letters == letter
            errors[rows] = _mean_point_distance(points[rows], self.references[members]).min(axis=1)
        return errors

    def size_ratio(self, paths: Sequence[Any] | np.ndarray, letters: Sequence[str]) -> np.ndarray:
        """``(B,)``: each path's :func:`rms_radius` over the median radius of its letter's references."""
        radius = rms_radius(resample_paths(paths, self.n_points))
        letters = np.asarray(letters, dtype=str)
        return np.array([r / np.median(rms_radius(self.references[self.letters == letter]))
                         for r, letter in zip(radius, letters)])


def validated_classifier(sequences: LetterSequences, held_out_fraction: float = HELD_OUT_FRACTION,
                         seed: int = HELD_OUT_SEED, n_points: int = N_POINTS
                         ) -> tuple[LetterClassifier, dict[str, Any]]:
    """A :class:`LetterClassifier` on a stratified ``1 - held_out_fraction`` of the samples, and its
    check on the rest: ``accuracy`` (share of held-out samples given their own letter),
    ``accuracy_by_letter``, ``n_references``, ``n_held_out``, and the held-out samples' own
    ``shape_error`` quantiles per letter (``data_shape_error[letter] = {"median", "q90", "max"}``,
    data units): the scale a written letter's shape error is read against."""
    references, held_out = train_validation_split(len(sequences), held_out_fraction, seed,
                                                  labels=sequences.labels)
    classifier = LetterClassifier.from_sequences(sequences, references, n_points)
    paths = sequence_paths(sequences, held_out)
    truth = np.array([sequences.letter_key[label] for label in sequences.labels[held_out]])
    predicted, _ = classifier.classify(paths)
    errors = classifier.shape_error(paths, truth)
    report = {
        "accuracy": float(np.mean(predicted == truth)),
        "accuracy_by_letter": {letter: float(np.mean(predicted[truth == letter] == letter))
                               for letter in sequences.letter_key},
        "n_references": int(len(references)), "n_held_out": int(len(held_out)),
        "held_out_fraction": float(held_out_fraction), "seed": int(seed), "n_points": int(n_points),
        "data_shape_error": {letter: {"median": float(np.median(errors[truth == letter])),
                                      "q90": float(np.quantile(errors[truth == letter], 0.9)),
                                      "max": float(errors[truth == letter].max())}
                             for letter in sequences.letter_key},
    }
    return classifier, report
