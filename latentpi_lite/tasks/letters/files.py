"""Where the Character Trajectories data is: file names, pinned hashes, and the search for the file.

The UCI "Character Trajectories" data set (Ben H. Williams; UCI data set 175, CC BY 4.0; cite
Williams, Toussaint and Storkey, ICANN 2006 / NIPS 2008) comes as one of two files:

* the labelled half ``trajectories_train.mat`` (1429 samples) shipped as package data in
  ``latentpi_lite/data/character_trajectories/`` (with its README: source, licence, hash): what
  the package reads by default, so its results depend on no file outside the repository;
* the official archive ``character+trajectories.zip`` -> ``mixoutALL_shifted.mat`` (2858
  samples), fetched only by an explicit call of
  :func:`~latentpi_lite.tasks.letters.download.download_character_trajectories` into
  :func:`default_cache_dir`, and read when asked for (a path argument: a run context's
  ``letters_file``, from ``$LATENTPI_LETTERS_PATH``) or when the packaged half is missing.

:func:`find_letters_file` picks the file to load: an explicit path, or the first existing one of
:func:`known_locations`; when there is none it lists every place it looked and how to get the
file. The environment is read by :meth:`latentpi_lite.context.RunContext.from_environment`, never
here. Both .mat files have a pinned SHA-256, checked on every read of a
file of that name (:data:`KNOWN_SHA256`); the zip's is checked on download.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Sequence
from pathlib import Path

from latentpi_lite import config

UCI_ARCHIVE_URL = "https://archive.ics.uci.edu/static/public/175/character+trajectories.zip"
UCI_MAT_FILENAME = "mixoutALL_shifted.mat"
#: SHA-256 of the UCI zip (7,915,950 bytes) and of the .mat inside it, as published by
#: independent downloads of :data:`UCI_ARCHIVE_URL` (the zip's by several projects, the .mat's by
#: one, with a second download there). This repository has no copy of either file to hash; a
#: download whose hash differs is refused (naming both hashes), and ``download_record.json``
#: beside a downloaded file records what it got.
UCI_ARCHIVE_SHA256: str | None = "5d2db017ef0d8cf0e65ed060c9e90399f78eb9f1e3cb63e22ca8c3ef4ba67d52"
UCI_MAT_SHA256: str | None = "00ab9af03f74167b5ddee9d5f3e7ed3da8df0bc49d2e9c4078c51857fdc13ebe"

LABELLED_HALF_FILENAME = "trajectories_train.mat"
#: From data/character_trajectories/README.md; checked on every load of that file.
LABELLED_HALF_SHA256 = "97fd57710818c740f411985681c1cde11fdc5ce2e05ab988121a9f82854218fb"
#: The labelled half shipped with the package (found relative to it, wherever it is installed).
PACKAGED_HALF_PATH = Path(__file__).resolve().parents[2] / "data" / "character_trajectories" / LABELLED_HALF_FILENAME

#: Expected hashes by file name; a file with one of these names must match (when pinned).
KNOWN_SHA256: dict[str, str | None] = {
    LABELLED_HALF_FILENAME: LABELLED_HALF_SHA256,
    UCI_MAT_FILENAME: UCI_MAT_SHA256,
}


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


def default_cache_dir(cache_home: str | os.PathLike | None = None) -> Path:
    """Where :func:`download_character_trajectories` puts the official file by default.

    ``<cache_home>/latentpi/character_trajectories``; ``cache_home``: the user's cache root (a run
    context's ``cache_home``, ``$XDG_CACHE_HOME``), ``~/.cache`` when None. Outside the
    repository, so a download never shows up in ``git status``.
    """
    base = Path(cache_home).expanduser() if cache_home is not None else Path.home() / ".cache"
    return base / "latentpi" / "character_trajectories"


def known_locations(cache_home: str | os.PathLike | None = None) -> list[Path]:
    """The files :func:`find_letters_file` tries, in order, when no path is given.

    1. the labelled half shipped with the package (:data:`PACKAGED_HALF_PATH`): when present it
       wins, so what the package computes depends on no file outside the repository;
    2. the official ``mixoutALL_shifted.mat`` in :func:`default_cache_dir` of ``cache_home``
       (present only after an explicit download), used only when the packaged half is missing. To
       train on the whole data set, point ``$LATENTPI_LETTERS_PATH`` (or the path argument) at it.
    """
    return [PACKAGED_HALF_PATH, Path(os.path.abspath(default_cache_dir(cache_home) / UCI_MAT_FILENAME))]


def _how_to_get_the_file(cache_home: str | os.PathLike | None = None) -> str:
    return (
        "To get the data: call latentpi_lite.tasks.letters.download.download_character_trajectories() (needs "
        f"network access to {UCI_ARCHIVE_URL}), or download that zip by hand and put its "
        f"{UCI_MAT_FILENAME} in {default_cache_dir(cache_home)}; or restore the packaged {LABELLED_HALF_FILENAME} "
        f"({PACKAGED_HALF_PATH}, e.g. `git checkout -- latentpi_lite/data`); or point "
        f"${config.LETTERS_PATH_ENV_VAR} (or the path argument) at the .mat file."
    )


def _resolve_given(path: Path, origin: str) -> Path:
    """An explicit path: a .mat file, or a folder holding a known one."""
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
                      search_locations: Sequence[str | os.PathLike] | None = None,
                      cache_home: str | os.PathLike | None = None) -> Path:
    """The Character Trajectories ``.mat`` to load.

    Precedence: ``path`` (a file, or a folder holding ``mixoutALL_shifted.mat`` or
    ``trajectories_train.mat``; a run context's ``letters_file``) > the first existing file of
    ``search_locations`` (default :func:`known_locations` of ``cache_home``). An explicit path that
    does not exist is an error; it never falls back to the known places.

    Raises :class:`LettersDataNotFoundError` (a ``FileNotFoundError``) listing every place looked
    at and how to get the file.
    """
    if path is not None and str(path).strip():
        return _resolve_given(Path(path), f"path={str(path)!r}")
    locations = [Path(p) for p in (known_locations(cache_home) if search_locations is None else search_locations)]
    for candidate in locations:
        if candidate.is_file():
            return candidate
    places = "\n".join(f"  - {place}" for place in locations) or "  (no places given)"
    raise LettersDataNotFoundError(
        f"No Character Trajectories file found (no path given, ${config.LETTERS_PATH_ENV_VAR} unset). Looked at:\n"
        f"{places}\n" + _how_to_get_the_file(cache_home),
        locations,
    )
