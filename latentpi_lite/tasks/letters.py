"""The letter-writing task: Character Trajectories data, closed-loop noisy rollouts, Fig. 2 curves.

Data section
============

The UCI "Character Trajectories" data set (Ben H. Williams; UCI data set 175, CC BY 4.0; cite
Williams, Toussaint and Storkey, ICANN 2006 / NIPS 2008): 2858 single-stroke handwritten letters
of 20 kinds, one writer, recorded on a WACOM tablet at 200 Hz. Each sample is a ``(3, T)`` array
of **x velocity, y velocity and pen-tip force velocity**: the recording was numerically
differentiated, Gaussian smoothed (sigma 2), normalised and time-shifted so that the velocity
profiles best match the set's mean (hence runs of zeros at both ends of every sample).

Two files are understood (:func:`read_letters_mat` tells them apart by their variables):

* the official archive ``character+trajectories.zip`` -> ``mixoutALL_shifted.mat`` with
  ``mixout`` (1 x 2858 cell of 3 x T arrays) and ``consts`` (a struct whose ``charlabels`` holds
  labels 1..20 and ``key`` the 20 letters). Fetched only by an explicit call of
  :func:`download_character_trajectories` (never implicitly, never in tests);
* the labelled half ``trajectories_train.mat`` (1429 samples; ``xtrain``, ``ytrain``, ``key``)
  shipped as package data in ``latentpi_lite/data/character_trajectories/`` (with its README:
  source, licence, hash) for offline use and CI.

Where the file is found: :func:`find_letters_file`. Loading: :func:`load_character_trajectories`
-> :class:`LetterDataset` (raw per-sample velocities, labels, letter key, source, sha256).
Preprocessing for the models: :func:`to_padded_sequences` -> :class:`LetterSequences`.
Splitting: :func:`train_validation_split`.

Preprocessing choices (all in :func:`to_padded_sequences`):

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
  Normalising the positions too departs from the predecessor (actions only): in the labelled half
  they reach about +-138 (x), +-91 (y), +-53 (force), which would saturate tanh layers. Min-max
  is not centred on 0, so "no motion" is not 0 in normalised action units (the heads' biases
  absorb this; always map back with ``action_scale.denormalise``).
* **Observation** = normalised position (3) + optionally a one-hot of the letter
  (``n_letters`` of the data set after :meth:`LetterDataset.select`; 20 for all letters, which is
  the predecessor's 23-D observation).

Rollout section
===============

:func:`rollout_letter` writes a letter in closed loop with a trained policy, from the data's
start state (the origin), under observation noise (added to what the model sees) and plant noise
(added to the displacement the pen makes), both in normalised units (see the comment block
there). :func:`data_latents` encodes the data with the model being judged, and
:func:`frechet_curves` gives the per-step Frechet distance of rollouts to the data, in that
model's latent space and in the shared 3-D position space (Fig. 2). The experiment around them
(training, sweeps, the figure) is :mod:`latentpi_lite.experiments.fig2_letters`.
"""

from __future__ import annotations

# ==================================================================================================
# Character Trajectories data: finding, downloading, reading, preprocessing, splitting.
# Self-contained: depends only on numpy, scipy.io, the standard library, config and provenance.
# ==================================================================================================

import datetime as _dt
import hashlib
import io
import os
import urllib.error
import urllib.request
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import scipy.io

from latentpi_lite.pipeline import config
from latentpi_lite.pipeline.provenance import atomic_write_bytes, atomic_write_json

LETTERS_PATH_ENV_VAR = "LATENTPI_LETTERS_PATH"

UCI_ARCHIVE_URL = "https://archive.ics.uci.edu/static/public/175/character+trajectories.zip"
UCI_MAT_FILENAME = "mixoutALL_shifted.mat"
#: SHA-256 of the UCI zip and of the .mat inside it. Not yet known: the machine this was written
#: on could not reach archive.ics.uci.edu. ``None`` means "do not check; print and record the hash
#: (in ``download_record.json`` beside the file) on the first download" -- then pin it here.
UCI_ARCHIVE_SHA256: str | None = None
UCI_MAT_SHA256: str | None = None

LABELLED_HALF_FILENAME = "trajectories_train.mat"
#: From data/character_trajectories/README.md; checked on every load of that file.
LABELLED_HALF_SHA256 = "97fd57710818c740f411985681c1cde11fdc5ce2e05ab988121a9f82854218fb"
#: The labelled half shipped with the package (found relative to it, wherever it is installed).
PACKAGED_HALF_PATH = Path(__file__).resolve().parents[1] / "data" / "character_trajectories" / LABELLED_HALF_FILENAME

#: Expected hashes by file name; a file with one of these names must match (when pinned).
KNOWN_SHA256: dict[str, str | None] = {
    LABELLED_HALF_FILENAME: LABELLED_HALF_SHA256,
    UCI_MAT_FILENAME: UCI_MAT_SHA256,
}

CHANNELS = ("x", "y", "pen_force")          # the three rows of every sample, in order
PAPER_LETTERS = ("a", "m", "o", "q")        # the letters of the paper's Fig. 2


class LettersDataNotFoundError(FileNotFoundError):
    """No Character Trajectories file where we looked; ``searched`` lists the places."""

    def __init__(self, message: str, searched: Sequence[Path]):
        super().__init__(message)
        self.searched = tuple(searched)


class LettersChecksumError(ValueError):
    """A file's SHA-256 differs from the one pinned for it."""


def sha256_of_file(path: str | os.PathLike) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


# -------------------------------------------------------------------------------- finding the file

def default_cache_dir() -> Path:
    """Where :func:`download_character_trajectories` puts the official file by default.

    ``$XDG_CACHE_HOME/latentpi/character_trajectories`` (``~/.cache/...`` when unset): outside
    the repository, so a download never shows up in ``git status``.
    """
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "latentpi" / "character_trajectories"


def known_locations() -> list[Path]:
    """The files :func:`find_letters_file` tries, in order, when no path is given.

    1. the official ``mixoutALL_shifted.mat`` in :func:`default_cache_dir` (present only after an
       explicit download; preferred because it is the whole data set);
    2. the labelled half shipped with the package (:data:`PACKAGED_HALF_PATH`).
    """
    return [Path(os.path.abspath(default_cache_dir() / UCI_MAT_FILENAME)), PACKAGED_HALF_PATH]


def _how_to_get_the_file() -> str:
    return (
        "To get the data: call latentpi_lite.tasks.letters.download_character_trajectories() (needs "
        f"network access to {UCI_ARCHIVE_URL}), or download that zip by hand and put its "
        f"{UCI_MAT_FILENAME} in {default_cache_dir()}; or restore the packaged {LABELLED_HALF_FILENAME} "
        f"({PACKAGED_HALF_PATH}, e.g. `git checkout -- latentpi_lite/data`); or point "
        f"${LETTERS_PATH_ENV_VAR} (or the path argument) at the .mat file."
    )


def _resolve_given(path: Path, origin: str) -> Path:
    """An explicit path (argument or env var): a .mat file, or a folder holding a known one."""
    path = path.expanduser()
    if path.is_file():
        return path
    if path.is_dir():
        inside = [path / UCI_MAT_FILENAME, path / LABELLED_HALF_FILENAME]
        for candidate in inside:
            if candidate.is_file():
                return candidate
        searched = inside
    else:
        searched = [path]
    places = "\n".join(f"  - {place}" for place in searched)
    raise LettersDataNotFoundError(
        f"Character Trajectories file given by {origin} not found. Looked at:\n{places}\n"
        + _how_to_get_the_file(),
        searched,
    )


def find_letters_file(path: str | os.PathLike | None = None, *,
                      search_locations: Sequence[str | os.PathLike] | None = None) -> Path:
    """The Character Trajectories ``.mat`` to load.

    Precedence: ``path`` (a file, or a folder holding ``mixoutALL_shifted.mat`` or
    ``trajectories_train.mat``) > ``$LATENTPI_LETTERS_PATH`` (same) > the first existing file of
    ``search_locations`` (default :func:`known_locations`). An explicit path or env var that does
    not exist is an error; it never falls back to the known places.

    Raises :class:`LettersDataNotFoundError` (a ``FileNotFoundError``) listing every place looked
    at and how to get the file.
    """
    if path is not None:
        return _resolve_given(Path(path), f"path={str(path)!r}")
    from_env = os.environ.get(LETTERS_PATH_ENV_VAR, "").strip()
    if from_env:
        return _resolve_given(Path(from_env), f"${LETTERS_PATH_ENV_VAR}={from_env!r}")
    locations = [Path(p) for p in (known_locations() if search_locations is None else search_locations)]
    for candidate in locations:
        if candidate.is_file():
            return candidate
    places = "\n".join(f"  - {place}" for place in locations) or "  (no places given)"
    raise LettersDataNotFoundError(
        f"No Character Trajectories file found (${LETTERS_PATH_ENV_VAR} is unset). Looked at:\n"
        f"{places}\n" + _how_to_get_the_file(),
        locations,
    )


# ------------------------------------------------------------------------------------ downloading

def download_character_trajectories(cache_dir: str | os.PathLike | None = None, *,
                                    url: str = UCI_ARCHIVE_URL,
                                    expected_sha256: str | None = UCI_ARCHIVE_SHA256,
                                    expected_mat_sha256: str | None = UCI_MAT_SHA256,
                                    timeout_s: float = 120.0, overwrite: bool = False) -> Path:
    """Download the official zip, check it, and unpack ``mixoutALL_shifted.mat`` into ``cache_dir``.

    Only ever called explicitly (nothing in the package calls it). ``cache_dir`` defaults to
    :func:`default_cache_dir`, one of the places :func:`find_letters_file` looks. An existing file
    is kept unless ``overwrite``.

    Honest status of the hash: ``UCI_ARCHIVE_SHA256`` is ``None`` because the hash was not known
    when this was written. With ``expected_sha256=None`` the download is not checked; its
    SHA-256 (and the .mat's) is printed and recorded in ``download_record.json`` beside the file,
    to be pinned in ``UCI_ARCHIVE_SHA256`` / ``UCI_MAT_SHA256``. With a hash given (either), a
    mismatch raises :class:`LettersChecksumError` and nothing is written. ``url`` may be a
    ``file://`` URL of a zip obtained by hand.

    The unpacked file is parsed once (:func:`read_letters_mat`) so a changed layout fails here.
    Returns the path of the ``.mat``.
    """
    cache_dir = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    target = cache_dir / UCI_MAT_FILENAME
    if target.is_file() and not overwrite:
        return target
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as response:
            archive = response.read()
    except (urllib.error.URLError, OSError) as error:
        raise ConnectionError(
            f"could not download {url}: {error}. Without network access, download the zip "
            f"elsewhere and put its {UCI_MAT_FILENAME} in {cache_dir}, or set "
            f"${LETTERS_PATH_ENV_VAR}."
        ) from error
    archive_sha256 = hashlib.sha256(archive).hexdigest()
    if expected_sha256 is not None and archive_sha256 != expected_sha256.lower():
        raise LettersChecksumError(
            f"{url}: sha256 {archive_sha256} differs from the expected {expected_sha256}; "
            "nothing written"
        )
    try:
        with zipfile.ZipFile(io.BytesIO(archive)) as bundle:
            members = bundle.namelist()
            matches = [name for name in members if Path(name).name == UCI_MAT_FILENAME]
            if not matches:
                raise ValueError(f"{url}: the zip holds no {UCI_MAT_FILENAME}; it holds {members}")
            mat_bytes = bundle.read(matches[0])
    except zipfile.BadZipFile as error:
        raise ValueError(f"{url}: not a zip archive ({len(archive)} bytes): {error}") from error
    mat_sha256 = hashlib.sha256(mat_bytes).hexdigest()
    if expected_mat_sha256 is not None and mat_sha256 != expected_mat_sha256.lower():
        raise LettersChecksumError(
            f"{url}: {UCI_MAT_FILENAME} has sha256 {mat_sha256}, expected {expected_mat_sha256}; "
            "nothing written"
        )
    atomic_write_bytes(target, mat_bytes)
    atomic_write_json(cache_dir / "download_record.json", {
        "url": url,
        "archive_sha256": archive_sha256,
        "archive_members": members,
        "mat_file": matches[0],
        "mat_sha256": mat_sha256,
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "checked_against": expected_sha256,
    })
    if expected_sha256 is None:
        print(f"Downloaded {url}\n  zip sha256 {archive_sha256}\n  {UCI_MAT_FILENAME} sha256 "
              f"{mat_sha256}\nPin these as UCI_ARCHIVE_SHA256 / UCI_MAT_SHA256 in "
              "latentpi_lite/tasks/letters.py.")
    read_letters_mat(target, check_hash=False)
    return target


# ---------------------------------------------------------------------------------------- reading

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
    match it (:class:`LettersChecksumError`). Wrong variables, shapes or labels raise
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
    except (ValueError, TypeError, EOFError, scipy.io.matlab.MatReadError) as error:
        raise ValueError(f"{path}: not a readable MATLAB .mat file: {error}") from error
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


def load_character_trajectories(path: str | os.PathLike | None = None, *,
                                check_hash: bool = True) -> LetterDataset:
    """Find (:func:`find_letters_file`) and read (:func:`read_letters_mat`) the data set."""
    return read_letters_mat(find_letters_file(path), check_hash=check_hash)


# ---------------------------------------------------------------------------------- preprocessing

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
    """Positions, observations, actions and masks for the models (choices: module docstring).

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
    n = len(dataset)

    steps = np.arange(max_length)
    mask = steps[None, :] < lengths[:, None]                                 # (N, T_max)
    action_mask = steps[None, :] < (lengths - 1)[:, None]                    # (N, T_max)
    velocities = np.zeros((n, max_length, 3))
    for index, sample in enumerate(dataset.velocities):                      # padding only
        velocities[index, : sample.shape[0]] = sample
    # Zero padded velocities keep the cumulative sum flat after the end, so its differences are
    # exactly the displacements on valid steps; padding is zeroed below.
    positions = np.cumsum(velocities, axis=1)                                # (N, T_max, 3)
    actions = np.zeros_like(positions)
    actions[:, :-1] = positions[:, 1:] - positions[:, :-1]
    positions = np.where(mask[..., None], positions, 0.0)
    actions = np.where(action_mask[..., None], actions, 0.0)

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

    normalised_actions = np.where(action_mask[..., None], action_scale.normalise(actions), 0.0)
    state = np.where(mask[..., None], position_scale.normalise(positions), 0.0)
    if one_hot:
        letter_code = np.eye(len(dataset.letter_key))[dataset.labels]         # (N, K)
        letter_code = np.where(mask[..., None], letter_code[:, None, :], 0.0)  # (N, T_max, K)
        observations = np.concatenate([state, letter_code], axis=-1)
    else:
        observations = state
    return LetterSequences(
        positions=positions, observations=observations, actions=normalised_actions, mask=mask,
        action_mask=action_mask, lengths=lengths, labels=dataset.labels.copy(),
        sample_ids=dataset.sample_ids.copy(), letter_key=dataset.letter_key,
        action_scale=action_scale, position_scale=position_scale, one_hot=one_hot,
        source=dataset.source, sha256=dataset.sha256,
    )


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
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an int >= 1, got {n!r}")
    if not 0.0 <= float(validation_fraction) < 1.0:
        raise ValueError(f"validation_fraction must be in [0, 1), got {validation_fraction!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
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


# ==================================================================================================
# End of the data section. Rollouts and Fig. 2 follow below (added separately).
# ==================================================================================================


# ==================================================================================================
# Closed-loop rollouts under observation and plant noise, and the per-step Frechet curves (Fig. 2).
# Depends on the data section above, numpy, torch (through the model) and latentpi_lite.core.metrics.
# ==================================================================================================

from latentpi_lite.core import metrics  # noqa: E402  (kept out of the self-contained data section)
#
# The plant is the pen tip: a 3-D point (x, y, pen force) in the data's units that moves by the
# commanded displacement each step. Rollouts start where every sample of the data starts, at the
# origin (the first velocity samples are zero). Each step t, for every rollout b:
#
#     seen_t     = position_scale.normalise(x_t) + sigma_obs[b] * eps_t        (what the model sees)
#     a_t        = policy.act([seen_t, one_hot(letter)])                   (normalised displacement)
#     x_{t+1}    = x_t + action_scale.denormalise(a_t + sigma_plant[b] * eta_t)       (the plant)
#
# eps, eta ~ N(0, I) per step and channel. So both noise levels are in *normalised* units: a
# fraction of each channel's half-range (positions span [-1, 1] for the observation noise; the
# per-step displacements span [-1, 1] for the plant noise). Observation noise changes only what
# the model sees; plant noise changes only where the pen goes (the model then sees that, clean).

@dataclass(frozen=True, eq=False)
class LetterRollouts:
    """Closed-loop rollouts of one letter (made by :func:`rollout_letter`).

    ================= ==================== ===============================================
    field             shape                meaning
    ================= ==================== ===============================================
    positions         ``(B, T, 3)``        plant states, data units; ``positions[:, 0]``
                                           is the start
    observations      ``(B, T, obs_dim)``  what the model saw (noisy normalised position
                                           [+ one-hot])
    actions           ``(B, T, 3)``        the model's outputs, normalised units; the last
                                           step's action is computed (for its latent) but
                                           never applied
    latents           ``(B, T, d)``        the encoder means at each step
                                           (``policy.last_latent``)
    skills            ``(B, T)`` int64     the active skill at each step
    obs_noise_std     ``(B,)``             sigma_obs of each rollout (normalised units)
    plant_noise_std   ``(B,)``             sigma_plant of each rollout (normalised units)
    letter            str                  the letter written
    ================= ==================== ===============================================
    """

    positions: np.ndarray
    observations: np.ndarray
    actions: np.ndarray
    latents: np.ndarray
    skills: np.ndarray
    obs_noise_std: np.ndarray
    plant_noise_std: np.ndarray
    letter: str

    def __len__(self) -> int:
        return self.positions.shape[0]

    def where(self, select: np.ndarray) -> LetterRollouts:
        """The rollouts where the bool ``select (B,)`` is True (e.g. one noise level)."""
        select = np.asarray(select)
        if select.dtype != bool or select.shape != (len(self),):
            raise ValueError(f"select must be a bool array of shape ({len(self)},), got "
                             f"{select.dtype} {select.shape}")
        fields = ("positions", "observations", "actions", "latents", "skills", "obs_noise_std",
                  "plant_noise_std")
        return replace(self, **{name: getattr(self, name)[select] for name in fields})


def rollout_noise(seed: int | Sequence[int], n_rollouts: int, n_steps: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The standard normal draws ``(eps, eta)``, each ``(n_rollouts, n_steps, 3)``, of a rollout batch.

    From ``numpy.random.default_rng(seed)`` (``seed`` an int or a sequence of ints, e.g.
    ``(model_seed, letter_index)``): first the observation noise, then the plant noise. Both are
    always drawn, so a zero level of one kind leaves the other kind's draws unchanged, and two
    models rolled out with the same seed meet the same noise (common random numbers).
    """
    if isinstance(n_rollouts, bool) or not isinstance(n_rollouts, (int, np.integer)) or n_rollouts < 1:
        raise ValueError(f"n_rollouts must be an int >= 1, got {n_rollouts!r}")
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise ValueError(f"n_steps must be an int >= 1, got {n_steps!r}")
    rng = np.random.default_rng(seed)
    observation_noise = rng.standard_normal((n_rollouts, n_steps, 3))
    plant_noise = rng.standard_normal((n_rollouts, n_steps, 3))
    return observation_noise, plant_noise


def _noise_levels(value, n_rollouts: int, name: str) -> np.ndarray:
    levels = np.asarray(value, dtype=np.float64)
    if levels.ndim == 0:
        levels = np.full(n_rollouts, float(levels))
    if levels.shape != (n_rollouts,):
        raise ValueError(f"{name} must be a number or shape ({n_rollouts},), got shape {levels.shape}")
    if not np.all(np.isfinite(levels)) or np.any(levels < 0):
        raise ValueError(f"{name} must be finite and >= 0, got {levels[~(np.isfinite(levels) & (levels >= 0))][:5]}")
    return levels


def rollout_letter(policy, sequences: LetterSequences, letter: str, n_steps: int, *,
                   obs_noise_std=0.0, plant_noise_std=0.0, n_rollouts: int | None = None,
                   seed: int | Sequence[int] = 0) -> LetterRollouts:
    """Write ``letter`` ``B`` times in closed loop, all rollouts in one policy batch.

    ================ ======================= ================================================
    argument         shape / type            meaning
    ================ ======================= ================================================
    policy           SkillPolicy             a trained model's policy (``reset`` is called)
    sequences        LetterSequences         supplies ``letter_key``, ``one_hot`` and the two
                                             scales the model was trained with
    letter           str                     one of ``sequences.letter_key``
    n_steps          int                     states per rollout ``T`` (the letter's length in
                                             the data: every sample of a letter has the same)
    obs_noise_std    float or ``(B,)``       sigma_obs per rollout, normalised units
    plant_noise_std  float or ``(B,)``       sigma_plant per rollout, normalised units
    n_rollouts       int or None             ``B``; needed when both stds are scalars
    seed             int or ints             seeds :func:`rollout_noise`
    returns          :class:`LetterRollouts`
    ================ ======================= ================================================

    One ``policy.act`` per step for the whole batch (the dynamics are the comment block above
    this function). ``T`` states take ``T`` calls: the last is made for its latent only, so the
    rollouts' latents cover the same ``T`` steps as the data's. With both stds zero every
    rollout is the same (the policy is deterministic: argmax skill, mean action).
    """
    from latentpi_lite.core.model import SkillPolicy    # torch stays out of the data section's imports

    if not isinstance(policy, SkillPolicy):
        raise ValueError(f"policy must be a SkillPolicy, got {type(policy).__name__}")
    if letter not in sequences.letter_key:
        raise ValueError(f"letter {letter!r} is not one of the model's letters {sequences.letter_key}")
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise ValueError(f"n_steps must be an int >= 1, got {n_steps!r}")
    sizes = {np.size(value) for value in (obs_noise_std, plant_noise_std) if np.ndim(value) > 0}
    if n_rollouts is None:
        if not sizes:
            raise ValueError("give n_rollouts, or the noise stds as (B,) arrays")
        n_rollouts = sizes.pop()
    obs_noise_std = _noise_levels(obs_noise_std, n_rollouts, "obs_noise_std")
    plant_noise_std = _noise_levels(plant_noise_std, n_rollouts, "plant_noise_std")
    eps, eta = rollout_noise(seed, n_rollouts, n_steps)

    n_letters = len(sequences.letter_key)
    one_hot = np.zeros((n_rollouts, n_letters if sequences.one_hot else 0))
    if sequences.one_hot:
        one_hot[:, sequences.letter_key.index(letter)] = 1.0
    expected_obs_dim = 3 + one_hot.shape[1]
    if policy.model.cfg.obs_dim != expected_obs_dim:
        raise ValueError(f"the model takes obs_dim={policy.model.cfg.obs_dim}, the sequences give "
                         f"{expected_obs_dim} (3 positions + {one_hot.shape[1]} one-hot)")

    positions = np.zeros((n_rollouts, n_steps, 3))
    observations = np.zeros((n_rollouts, n_steps, expected_obs_dim))
    actions = np.zeros((n_rollouts, n_steps, 3))
    latents = np.zeros((n_rollouts, n_steps, policy.model.cfg.latent_dim))
    skills = np.zeros((n_rollouts, n_steps), dtype=np.int64)
    policy.reset(n_rollouts)
    # The plant is sequential by nature; each step handles the whole batch at once.
    for step in range(n_steps):
        seen = sequences.position_scale.normalise(positions[:, step]) + obs_noise_std[:, None] * eps[:, step]
        observations[:, step] = np.concatenate([seen, one_hot], axis=1)
        actions[:, step] = policy.act(observations[:, step])
        latents[:, step] = policy.last_latent
        skills[:, step] = policy.last_skill
        if step + 1 < n_steps:
            applied = actions[:, step] + plant_noise_std[:, None] * eta[:, step]
            positions[:, step + 1] = positions[:, step] + sequences.action_scale.denormalise(applied)
    return LetterRollouts(positions=positions, observations=observations, actions=actions,
                          latents=latents, skills=skills, obs_noise_std=obs_noise_std,
                          plant_noise_std=plant_noise_std, letter=letter)


def data_latents(model, sequences: LetterSequences) -> np.ndarray:
    """The model's latents of the data: ``(N, T_max, d)`` encoder means, zero on padding.

    Whole sequences through ``model.predict`` (the LSTM runs over each sequence from its start,
    as in a rollout), so step ``t`` of the data and step ``t`` of a rollout are encoded alike.
    """
    latent = model.predict(sequences.observations, sequences.mask)["latent"].cpu().numpy()
    return np.where(sequences.mask[..., None], latent, 0.0)


def frechet_curves(rollouts: LetterRollouts, sequences: LetterSequences, latents_of_data: np.ndarray,
                   *, squared: bool = True, min_samples: int = 2) -> dict[str, np.ndarray]:
    """Per-step Frechet distance of the rollouts to the data of the same letter, in two spaces.

    ================ ===================== ===========================================
    argument         shape                 meaning
    ================ ===================== ===========================================
    rollouts         ``B`` rollouts of T   one letter (any noise levels mixed as given)
    sequences        ``N`` sequences       the data (every letter; rows of the letter used)
    latents_of_data  ``(N, T_max, d)``     :func:`data_latents` of the same model
    returns          dict                  ``latent`` and ``position``, each ``(T,)``
    ================ ===================== ===========================================

    ``latent``: between the rollouts' latents and the data's latents at each step, both
    encoded by the model being judged. ``position``: the same in the 3-D data space (data units),
    shared by every model. Squared by default (the FID convention). Steps beyond the data's
    valid length, or with fewer than ``min_samples`` valid sequences, are NaN.
    """
    if latents_of_data.shape[:2] != sequences.mask.shape:
        raise ValueError(f"latents_of_data (N, T_max, d) = {latents_of_data.shape} does not match the "
                         f"sequences' mask {sequences.mask.shape}")
    if latents_of_data.shape[2] != rollouts.latents.shape[2]:
        raise ValueError(f"latent dims differ: data {latents_of_data.shape[2]}, rollouts "
                         f"{rollouts.latents.shape[2]} (encode both with the same model)")
    rows = np.flatnonzero(sequences.labels == sequences.letter_key.index(rollouts.letter))
    n_steps = rollouts.positions.shape[1]
    if n_steps > sequences.max_length:
        raise ValueError(f"rollouts have {n_steps} steps, the data only {sequences.max_length}")
    data_mask = sequences.mask[rows, :n_steps]
    return {
        "latent": metrics.frechet_distance_per_step(
            rollouts.latents, latents_of_data[rows, :n_steps], y_mask=data_mask, squared=squared,
            min_samples=min_samples),
        "position": metrics.frechet_distance_per_step(
            rollouts.positions, sequences.positions[rows, :n_steps], y_mask=data_mask,
            squared=squared, min_samples=min_samples),
    }
