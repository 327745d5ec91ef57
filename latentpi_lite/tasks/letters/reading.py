"""Reading a Character Trajectories ``.mat`` into a :class:`LetterDataset`.

Each sample is one single-stroke handwritten letter (20 kinds, one writer, recorded on a WACOM
tablet at 200 Hz), stored as a ``(3, T)`` array of **x velocity, y velocity and pen-tip force
velocity**: the recording was numerically differentiated, Gaussian smoothed (sigma 2), normalised
and time-shifted so that the velocity profiles best match the set's mean (hence runs of zeros at
both ends of every sample). :func:`read_letters_mat` reads either layout -- the official file's
``mixout`` (1 x 2858 cell of 3 x T arrays) and ``consts`` (a struct whose ``charlabels`` holds
labels 1..20 and ``key`` the 20 letters), or the labelled half's ``xtrain``, ``ytrain``, ``key``
-- checks the pinned hash and every variable, and returns the raw samples time-major;
:func:`load_character_trajectories` finds the file first; :func:`check_letters_file` finds and
checks it once, for callers that must fail before any work when the data is unusable.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from latentpi_lite.tasks.letters.files import (
    KNOWN_SHA256, LettersChecksumError, LettersDataNotFoundError, find_letters_file, sha256_of_file,
)

CHANNELS = ("x", "y", "pen_force")          # the three rows of every sample, in order
PAPER_LETTERS = ("a", "m", "o", "q")        # the letters of the paper's Fig. 2


@dataclass(frozen=True, eq=False)
class LetterDataset:
    """Raw Character Trajectories samples, as read from one file.

    ============== ======================= =======================================================
    field          type / shape            meaning
    ============== ======================= =======================================================
    velocities     tuple of ``(T_i, 3)``   per-sample (x, y, pen force) velocities, file units,
                                           time-major (the file stores ``(3, T_i)``), float64
    labels         ``(N,)`` int64          0-based index into ``letter_key``
    letter_key     tuple of str            the letters, e.g. ``("a", "b", ...)``
    sample_ids     ``(N,)`` int64          index of each sample in the file (kept by ``select``)
    source         str                     which file layout and where it came from
    path           Path                    the file read
    sha256         str                     the file's SHA-256
    ============== ======================= =======================================================
    """

    velocities: tuple[np.ndarray, ...]
    labels: np.ndarray
    letter_key: tuple[str, ...]
    sample_ids: np.ndarray
    source: str
    path: Path
    sha256: str

    def __post_init__(self) -> None:
        n = len(self.velocities)
        labels = np.asarray(self.labels)
        if labels.shape != (n,):
            raise ValueError(f"labels has shape {labels.shape}, expected ({n},) for {n} samples")
        if np.asarray(self.sample_ids).shape != (n,):
            raise ValueError(f"sample_ids has shape {np.asarray(self.sample_ids).shape}, expected ({n},)")
        if len(set(self.letter_key)) != len(self.letter_key):
            raise ValueError(f"letter_key has repeated letters: {self.letter_key}")
        if n and (labels.min() < 0 or labels.max() >= len(self.letter_key)):
            raise ValueError(
                f"labels must lie in 0..{len(self.letter_key) - 1}, got {labels.min()}..{labels.max()}"
            )
        for index, sample in enumerate(self.velocities):
            if sample.ndim != 2 or sample.shape[1] != 3 or sample.shape[0] < 2:
                raise ValueError(
                    f"sample {index}: velocities of shape {sample.shape}, expected (T, 3), T >= 2"
                )

    def __len__(self) -> int:
        return len(self.velocities)

    @property
    def lengths(self) -> np.ndarray:
        """``(N,)`` number of time steps of each sample."""
        return np.array([sample.shape[0] for sample in self.velocities], dtype=np.int64)

    @property
    def letters(self) -> tuple[str, ...]:
        """The letter of each sample."""
        return tuple(self.letter_key[label] for label in self.labels)

    def counts(self) -> dict[str, int]:
        """Samples per letter, in ``letter_key`` order."""
        per_label = np.bincount(self.labels, minlength=len(self.letter_key))
        return {letter: int(count) for letter, count in zip(self.letter_key, per_label)}

    def select(self, letters: Iterable[str] = PAPER_LETTERS) -> LetterDataset:
        """The samples of ``letters`` only (a string such as ``"amoq"`` also works).

        The result's ``letter_key`` is ``letters`` in the given order and its labels index it, so
        a one-hot built from it has ``len(letters)`` entries; samples keep their file order and
        their ``sample_ids``.
        """
        wanted = tuple(letters)
        if not wanted:
            raise ValueError("select() needs at least one letter")
        unknown = [letter for letter in wanted if letter not in self.letter_key]
        if unknown:
            raise ValueError(f"letters {unknown} are not in this data set's key {self.letter_key}")
        if len(set(wanted)) != len(wanted):
            raise ValueError(f"letters repeated in {wanted}")
        old_to_new = np.full(len(self.letter_key), -1, dtype=np.int64)
        for new_label, letter in enumerate(wanted):
            old_to_new[self.letter_key.index(letter)] = new_label
        keep = np.flatnonzero(old_to_new[self.labels] >= 0)
        return replace(
            self,
            velocities=tuple(self.velocities[i] for i in keep),
            labels=old_to_new[self.labels[keep]],
            letter_key=wanted,
            sample_ids=self.sample_ids[keep],
            source=f"{self.source}; letters {''.join(wanted)}",
        )


def _as_flat_objects(value: Any, path: Path, name: str) -> np.ndarray:
    """A MATLAB cell row/column (object array, (1, N), (N, 1) or (N,)) flattened to (N,)."""
    array = np.asarray(value)
    if array.dtype != object or array.ndim > 2 or (array.ndim == 2 and min(array.shape) != 1):
        raise ValueError(
            f"{path}: variable {name!r} should be a 1 x N cell array, got dtype {array.dtype} "
            f"shape {array.shape}"
        )
    return array.reshape(-1)


def _parse_samples(cells: np.ndarray, path: Path, name: str) -> tuple[np.ndarray, ...]:
    samples = []
    for index, cell in enumerate(cells):
        sample = np.asarray(cell)
        numeric = np.issubdtype(sample.dtype, np.number)
        if sample.ndim != 2 or sample.shape[0] != 3 or sample.shape[1] < 2 or not numeric:
            raise ValueError(
                f"{path}: variable {name!r} sample {index} has dtype {sample.dtype} shape "
                f"{sample.shape}, expected a numeric (3, T) array with T >= 2"
            )
        sample = sample.astype(np.float64).T.copy()            # (T, 3): time-major like the models
        if not np.all(np.isfinite(sample)):
            bad_steps = np.flatnonzero(~np.all(np.isfinite(sample), axis=1))
            raise ValueError(
                f"{path}: variable {name!r} sample {index} has NaN/inf values at time steps "
                f"{bad_steps[:10].tolist()}"
            )
        samples.append(sample)
    return tuple(samples)


def _parse_labels(value: Any, n_samples: int, n_letters: int, path: Path, name: str) -> np.ndarray:
    raw = np.asarray(value)
    if raw.dtype == object or not np.issubdtype(raw.dtype, np.number):
        raise ValueError(f"{path}: variable {name!r} should be numeric labels, got dtype {raw.dtype}")
    labels = raw.reshape(-1).astype(np.float64)
    if labels.shape != (n_samples,):
        raise ValueError(
            f"{path}: variable {name!r} has {labels.size} labels (shape {raw.shape}) for "
            f"{n_samples} samples"
        )
    if not np.all(np.isfinite(labels)) or np.any(labels != np.round(labels)):
        raise ValueError(f"{path}: variable {name!r} holds non-integer labels")
    if labels.size and (labels.min() < 1 or labels.max() > n_letters):
        raise ValueError(
            f"{path}: variable {name!r} labels span {labels.min():g}..{labels.max():g}, "
            f"expected 1..{n_letters} (the key's length)"
        )
    return labels.astype(np.int64) - 1                          # MATLAB's 1-based -> 0-based


def _parse_key(value: Any, path: Path, name: str) -> tuple[str, ...]:
    letters = []
    for index, entry in enumerate(_as_flat_objects(value, path, name)):
        entry = np.asarray(entry).reshape(-1)
        if entry.size != 1 or not isinstance(entry[0], str) or len(entry[0]) != 1:
            raise ValueError(f"{path}: variable {name!r} entry {index} is {entry!r}, expected one letter")
        letters.append(str(entry[0]))
    if len(set(letters)) != len(letters):
        raise ValueError(f"{path}: variable {name!r} repeats letters: {letters}")
    return tuple(letters)


def read_letters_mat(path: str | os.PathLike, *, check_hash: bool = True) -> LetterDataset:
    """Read a Character Trajectories ``.mat`` in the official or the labelled-half layout.

    * official (``mixoutALL_shifted.mat``): ``mixout`` cell of ``(3, T)`` arrays and ``consts``
      struct with fields ``charlabels`` (1..K) and ``key`` (cell of K letters);
    * labelled half (``trajectories_train.mat``): ``xtrain`` cell of ``(3, T)``, ``ytrain``
      labels 1..K, ``key`` cell of K letters.

    With ``check_hash``, a file whose name is in :data:`KNOWN_SHA256` with a pinned hash must
    match it (:class:`LettersChecksumError`, naming the file and both hashes). A file the MATLAB
    reader cannot parse (truncated, corrupt, not a .mat) raises ``ValueError`` naming the file and
    the reader's error (kept as ``__cause__``). Wrong variables, shapes or labels raise
    ``ValueError`` naming the file and the variable; NaN/inf raises naming the sample index.
    """
    path = Path(path)
    if not path.is_file():
        raise LettersDataNotFoundError(f"no such file: {path}", [path])
    sha256 = sha256_of_file(path)
    expected = KNOWN_SHA256.get(path.name)
    if check_hash and expected is not None and sha256 != expected:
        raise LettersChecksumError(
            f"{path}: sha256 {sha256} differs from the pinned {expected} for {path.name}; the "
            "file is corrupt or a different version (pass check_hash=False to read it anyway)"
        )
    try:
        contents = scipy.io.loadmat(path, squeeze_me=False)
    except NotImplementedError as error:                       # MATLAB v7.3 (HDF5) files
        raise ValueError(f"{path}: MATLAB v7.3 files are not supported; save it as -v7: {error}") from error
    except Exception as error:      # noqa: BLE001 -- scipy's OSError, zlib.error, TypeError, ... on a damaged file
        raise ValueError(
            f"{path}: not a readable MATLAB .mat file ({path.stat().st_size} bytes; truncated or "
            f"corrupt?): {type(error).__name__}: {error}"
        ) from error
    try:
        return _dataset_from_contents(contents, path, sha256)
    except ValueError as error:
        if str(path) in str(error):
            raise
        raise ValueError(f"{path}: {error}") from error
    except Exception as error:      # noqa: BLE001 -- an unexpected structure: say which file
        raise ValueError(f"{path}: unexpected contents: {type(error).__name__}: {error}") from error


def _dataset_from_contents(contents: dict[str, Any], path: Path, sha256: str) -> LetterDataset:
    """The :class:`LetterDataset` in ``loadmat``'s ``contents`` of ``path`` (either layout)."""
    variables = sorted(name for name in contents if not name.startswith("__"))

    if "mixout" in contents or "consts" in contents:
        for required in ("mixout", "consts"):
            if required not in contents:
                raise ValueError(
                    f"{path}: official layout needs variables 'mixout' and 'consts'; "
                    f"{required!r} is missing (variables: {variables})"
                )
        consts = np.asarray(contents["consts"])
        field_names = consts.dtype.names or ()
        if consts.size != 1 or not {"charlabels", "key"} <= set(field_names):
            raise ValueError(
                f"{path}: variable 'consts' should be a struct with fields 'charlabels' and "
                f"'key', got shape {consts.shape} fields {field_names}"
            )
        consts = consts.reshape(-1)[0]
        samples = _parse_samples(_as_flat_objects(contents["mixout"], path, "mixout"), path, "mixout")
        key = _parse_key(consts["key"], path, "consts.key")
        labels = _parse_labels(consts["charlabels"], len(samples), len(key), path, "consts.charlabels")
        source = f"UCI Character Trajectories, official layout (mixout/consts), {path}"
    elif {"xtrain", "ytrain", "key"} <= set(contents):
        samples = _parse_samples(_as_flat_objects(contents["xtrain"], path, "xtrain"), path, "xtrain")
        key = _parse_key(contents["key"], path, "key")
        labels = _parse_labels(contents["ytrain"], len(samples), len(key), path, "ytrain")
        source = f"UCI Character Trajectories, labelled half (xtrain/ytrain/key), {path}"
    else:
        raise ValueError(
            f"{path}: expected variables 'mixout' + 'consts' (official UCI layout) or 'xtrain' + "
            f"'ytrain' + 'key' (labelled half); found {variables}"
        )
    return LetterDataset(
        velocities=samples, labels=labels, letter_key=key,
        sample_ids=np.arange(len(samples), dtype=np.int64), source=source, path=path, sha256=sha256,
    )


def load_character_trajectories(path: str | os.PathLike | None = None, *, check_hash: bool = True,
                                cache_home: str | os.PathLike | None = None) -> LetterDataset:
    """Find (:func:`find_letters_file`: ``path``, else the known places under ``cache_home``) and
    read (:func:`read_letters_mat`) the data set."""
    return read_letters_mat(find_letters_file(path, cache_home=cache_home), check_hash=check_hash)


_CHECKED_FILES: set[tuple[str, int, int, int]] = set()


def check_letters_file(path: str | os.PathLike | None = None, *,
                       cache_home: str | os.PathLike | None = None) -> Path:
    """Find (:func:`find_letters_file`) the data file and check that it can be used: it exists,
    its SHA-256 matches the one pinned for its name (:data:`KNOWN_SHA256`) and it reads as a
    Character Trajectories file (:func:`read_letters_mat`). Returns its path.

    Checked once per file version in this process (remembered by path, size, mtime and inode), so
    listing a sweep's jobs reads the file once. Raises :class:`LettersDataNotFoundError`,
    :class:`LettersChecksumError` or ``ValueError``, each naming the file.
    """
    found = find_letters_file(path, cache_home=cache_home)
    stat = found.stat()
    version = (str(found.resolve()), stat.st_size, stat.st_mtime_ns, stat.st_ino)
    if version not in _CHECKED_FILES:
        read_letters_mat(found)
        _CHECKED_FILES.add(version)
    return found
