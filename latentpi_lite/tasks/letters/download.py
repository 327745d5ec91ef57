"""The explicit download of the official Character Trajectories archive (never implicit, never in tests).

:func:`download_character_trajectories` fetches the UCI zip, checks it against the pinned hashes
when they are pinned, unpacks ``mixoutALL_shifted.mat`` into the cache folder that
:func:`~latentpi_lite.tasks.letters.files.find_letters_file` searches, records what it got
(``download_record.json``) and parses the file once.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import os
import urllib.error
import urllib.request
import zipfile
from collections.abc import Callable
from pathlib import Path

from latentpi_lite import config
from latentpi_lite.provenance import atomic_write_bytes, atomic_write_json
from latentpi_lite.tasks.letters.files import (
    UCI_ARCHIVE_SHA256, UCI_ARCHIVE_URL, UCI_MAT_FILENAME, UCI_MAT_SHA256,
    LettersChecksumError, default_cache_dir,
)
from latentpi_lite.tasks.letters.reading import read_letters_mat


def download_character_trajectories(cache_dir: str | os.PathLike | None = None, *,
                                    url: str = UCI_ARCHIVE_URL,
                                    expected_sha256: str | None = UCI_ARCHIVE_SHA256,
                                    expected_mat_sha256: str | None = UCI_MAT_SHA256,
                                    timeout_s: float = 120.0, overwrite: bool = False) -> Path:
    """Download the official zip, check it, and unpack ``mixoutALL_shifted.mat`` into ``cache_dir``.

    Only ever called explicitly (nothing in the package calls it). ``cache_dir`` defaults to
    :func:`default_cache_dir`, which :func:`find_letters_file` searches after the packaged half
    (so point ``$LATENTPI_LETTERS_PATH`` at the returned file to use it). An existing file is
    kept unless ``overwrite``.

    The zip and the .mat are checked against ``expected_sha256`` / ``expected_mat_sha256``
    (default: the pinned ``UCI_ARCHIVE_SHA256`` / ``UCI_MAT_SHA256``): a mismatch raises
    :class:`LettersChecksumError` naming both hashes, and nothing is written. With ``None`` that
    file is not checked and its SHA-256 is printed. Both hashes are recorded in
    ``download_record.json`` beside the file. ``url`` may be a ``file://`` URL of a zip obtained
    by hand.

    The unpacked file is parsed once (:func:`read_letters_mat`) so a changed layout fails here.
    Returns the path of the ``.mat``.
    """
    cache_dir = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    target = cache_dir / UCI_MAT_FILENAME
    if target.is_file() and not overwrite:
        return target
    archive = _fetch_archive(url, timeout_s)
    archive_sha256 = _checked_sha256(archive, expected_sha256, lambda digest: (
        f"{url}: sha256 {digest} differs from the expected {expected_sha256}; nothing written"))
    members, mat_name, mat_bytes = _mat_from_zip(archive, url)
    mat_sha256 = _checked_sha256(mat_bytes, expected_mat_sha256, lambda digest: (
        f"{url}: {UCI_MAT_FILENAME} has sha256 {digest}, expected {expected_mat_sha256}; nothing written"))
    atomic_write_bytes(target, mat_bytes)
    atomic_write_json(cache_dir / "download_record.json", {
        "url": url,
        "archive_sha256": archive_sha256,
        "archive_members": members,
        "mat_file": mat_name,
        "mat_sha256": mat_sha256,
        "date_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "checked_against": expected_sha256,
    })
    if expected_sha256 is None:
        print(f"Downloaded {url}\n  zip sha256 {archive_sha256}\n  {UCI_MAT_FILENAME} sha256 "
              f"{mat_sha256}\nPin these as UCI_ARCHIVE_SHA256 / UCI_MAT_SHA256 in "
              "latentpi_lite/tasks/letters/files.py.")
    read_letters_mat(target, check_hash=False)
    return target


def _fetch_archive(url: str, timeout_s: float) -> bytes:
    """The bytes at ``url``; ConnectionError saying how to do without the network if it fails."""
    try:
        with urllib.request.urlopen(url, timeout=timeout_s) as response:
            return response.read()
    except (urllib.error.URLError, OSError) as error:
        raise ConnectionError(
            f"could not download {url}: {error}. Without network access, download the zip "
            f"elsewhere and pass it as url='file:///path/to/the.zip', or point "
            f"${config.LETTERS_PATH_ENV_VAR} at its {UCI_MAT_FILENAME}."
        ) from error


def _checked_sha256(data: bytes, expected: str | None, mismatch: Callable[[str], str]) -> str:
    """The SHA-256 (hex) of ``data``; :class:`LettersChecksumError` with the message
    ``mismatch(digest)`` if ``expected`` is given and differs."""
    digest = hashlib.sha256(data).hexdigest()
    if expected is not None and digest != expected.lower():
        raise LettersChecksumError(mismatch(digest))
    return digest


def _mat_from_zip(archive: bytes, url: str) -> tuple[list[str], str, bytes]:
    """``(members, mat_name, mat_bytes)``: the zip's member names and its first
    ``mixoutALL_shifted.mat`` member, name and bytes; ValueError if it is no zip or holds none."""
    try:
        with zipfile.ZipFile(io.BytesIO(archive)) as bundle:
            members = bundle.namelist()
            matches = [name for name in members if Path(name).name == UCI_MAT_FILENAME]
            if not matches:
                raise ValueError(f"{url}: the zip holds no {UCI_MAT_FILENAME}; it holds {members}")
            return members, matches[0], bundle.read(matches[0])
    except zipfile.BadZipFile as error:
        raise ValueError(f"{url}: not a zip archive ({len(archive)} bytes): {error}") from error
