"""Headless Chromium for the pages' PNG stills: finding the browser, its version, a screenshot.

:func:`find_chromium` takes the browser it is given (a run context's ``chromium``, from
``$LATENTPI_CHROMIUM``), else looks for :data:`CHROMIUM_CANDIDATES` on ``PATH``, and says how to install one when there is none (:data:`CHROMIUM_INSTALL_HINT`);
:func:`render_page_png` screenshots an HTML page with software WebGL; :func:`read_png` reads a
PNG back. The candidate list is this module's :data:`CHROMIUM_CANDIDATES`, read at call time, so
setting it (``monkeypatch.setattr(browser, "CHROMIUM_CANDIDATES", ...)``, what tests do to pretend
there is no browser) changes what is tried.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from latentpi_lite import provenance

CHROMIUM_CANDIDATES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
#: How to get a browser for the stills (``make test`` runs scripts/ensure_chromium.sh, which does this).
CHROMIUM_INSTALL_HINT = ("install Debian's chromium (`sudo apt-get install -y --no-install-recommends "
                         "chromium`; `make test` does this when it can) or set $LATENTPI_CHROMIUM to a "
                         "Chromium or Chrome executable")


class MissingBrowserWarning(UserWarning):
    """No Chromium: the pages are written, their PNG stills are not."""


def find_chromium(chromium: str | os.PathLike | None = None) -> Path:
    """The Chromium executable: ``chromium`` if given (a run context's, ``$LATENTPI_CHROMIUM``), else
    the first of :data:`CHROMIUM_CANDIDATES` on ``PATH``; raises :class:`FileNotFoundError` saying
    how to install one (or that the given one is not a file)."""
    if chromium is not None and str(chromium).strip():
        if not Path(chromium).is_file():
            raise FileNotFoundError(f"the Chromium given ({str(chromium)!r}, e.g. $LATENTPI_CHROMIUM) is not a file")
        return Path(chromium)
    candidates = CHROMIUM_CANDIDATES
    for candidate in candidates:
        found = shutil.which(candidate)
        if found:
            return Path(found)
    raise FileNotFoundError(
        f"no Chromium found on PATH (tried {', '.join(candidates)}): {CHROMIUM_INSTALL_HINT}")


def chromium_available(chromium: str | os.PathLike | None = None) -> bool:
    """Whether :func:`find_chromium` finds a browser (``chromium``: the one given, if any)."""
    try:
        find_chromium(chromium)
    except FileNotFoundError:
        return False
    return True


def chromium_version(chromium: str | os.PathLike | None = None) -> str:
    """What the browser says of its version (e.g. ``"Chromium 156.0.8078.73"``), for provenance."""
    chromium = find_chromium(chromium)
    completed = subprocess.run([str(chromium), "--version"], capture_output=True, text=True, timeout=60)
    version = completed.stdout.strip().splitlines()[0] if completed.stdout.strip() else ""
    return version or f"{chromium.name} (version unknown: exit {completed.returncode})"


def render_page_png(page: str | os.PathLike, png_path: str | os.PathLike, *,
                    window_size: tuple[int, int] = (800, 600),
                    virtual_time_budget_ms: int | None = 4000, wait_ms: int | None = None,
                    timeout_s: float = 120.0, chromium: str | os.PathLike | None = None) -> Path:
    """Screenshot ``page`` (an HTML file) in headless Chromium (``chromium``, else :func:`find_chromium`'s
    search) into ``png_path`` (atomically).

    Flags that render WebGL here (software, SwiftShader): ``--headless --no-sandbox
    --disable-gpu --enable-unsafe-swiftshader`` and no ``--use-gl=swiftshader`` (that gives a blank
    page); a fresh ``--user-data-dir`` per call. Before the shot the page's JavaScript must run
    (Meshcat builds the scene): ``--virtual-time-budget`` (deterministic; the default), or
    ``wait_ms`` of real time (``--timeout``). Under virtual time a playing animation advances
    and every frame is rendered in software, which on the robot pages is slow (docs/decisions.md,
    'Tasks'): for an animated page use ``wait_ms``, which shows the scene after loading
    (headless Chromium draws no frames in between, so the animation does not advance).
    """
    if (virtual_time_budget_ms is None) == (wait_ms is None):
        raise ValueError(f"give exactly one of virtual_time_budget_ms ({virtual_time_budget_ms}) "
                         f"and wait_ms ({wait_ms})")
    page = Path(page).resolve()
    if not page.is_file():
        raise FileNotFoundError(f"no page to render: {page}")
    png_path = Path(png_path)
    chromium = find_chromium(chromium)
    with tempfile.TemporaryDirectory(prefix="latentpi_chromium_") as scratch:
        shot = Path(scratch) / "shot.png"
        command = [
            str(chromium), "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
            "--no-first-run", "--disable-background-networking", "--disable-component-update",
            "--disable-sync", "--enable-unsafe-swiftshader", f"--user-data-dir={scratch}/profile",
            f"--window-size={window_size[0]},{window_size[1]}", "--hide-scrollbars",
            (f"--virtual-time-budget={int(virtual_time_budget_ms)}" if wait_ms is None
             else f"--timeout={int(wait_ms)}"), f"--screenshot={shot}",
            page.as_uri(),
        ]
        completed = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s)
        if completed.returncode != 0 or not shot.is_file():
            raise RuntimeError(f"chromium failed (exit {completed.returncode}) on {page}:\n"
                               f"{completed.stderr[-2000:]}")
        provenance.atomic_write_bytes(png_path, shot.read_bytes())
    return png_path


def read_png(path: str | os.PathLike) -> np.ndarray:
    """``(H, W, 3)`` float RGB in [0, 1] of a PNG (matplotlib's reader)."""
    import matplotlib.image

    image = matplotlib.image.imread(str(path))
    return np.asarray(image[..., :3], dtype=np.float64)
