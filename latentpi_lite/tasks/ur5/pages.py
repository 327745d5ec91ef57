"""Writing runs as output: a top-view plot, and self-contained Meshcat pages with PNG stills.

:func:`export_page` writes ``vis.static_html()`` atomically with provenance; :func:`write_page`
draws runs in a :class:`~latentpi_lite.tasks.ur5.scene.WritingScene`, animates them, exports the
page and, optionally, a PNG still rendered in headless Chromium (:mod:`latentpi_lite.tasks.ur5.browser`):
one panel per arm, the camera straight above that arm's letters (:func:`top_down_camera`, the
letters filling about :data:`STILL_FILL` of the panel), the arms hidden and Meshcat's control
panel ("Open Controls") removed, each panel titled by the caller (e.g. the trail error beside the
letter's size). :func:`plot_trails` is the matplotlib top view.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from latentpi_lite import provenance

from latentpi_lite.tasks.ur5.browser import chromium_version, read_png, render_page_png
from latentpi_lite.tasks.ur5.kinematics import Ur5Arm, load_ur5
from latentpi_lite.tasks.ur5.scene import ArmDrawing, WritingScene, meshcat_visualizer
from latentpi_lite.tasks.ur5.writing import WritingRun


def plot_trails(runs: dict[str, WritingRun], colours: dict[str, str] | None = None, ax=None):
    """Top view of each run's pen trail (coloured) over its training letter (grey), in mm on the
    table, oriented as seen from the front of the robot (letter x right, letter y up).
    Returns the matplotlib figure."""
    import matplotlib.pyplot as plt

    if not runs:
        raise ValueError("no runs to plot")
    if ax is None:
        fig, ax = plt.subplots(figsize=(4.5, 3.5))
    fig = ax.figure
    for index, (label, run) in enumerate(runs.items()):
        origin = np.array(run.workspace.origin_xy_m)
        trail = (origin - run.pen_tip_m[:, :2]) * 1e3                    # mm, letter orientation
        reference = (origin - run.reference_m[:, :2]) * 1e3
        if index == 0 or not np.array_equal(run.reference_m, next(iter(runs.values())).reference_m):
            ax.plot(reference[:, 0], reference[:, 1], color="0.6", lw=4, alpha=0.5, zorder=1)
        colour = None if colours is None else colours.get(label)
        ax.plot(trail[:, 0], trail[:, 1], lw=1.4, color=colour, label=label, zorder=2)
    ax.plot([], [], color="0.6", lw=4, alpha=0.5, label="training letter")
    ax.set_aspect("equal")
    ax.set_xlabel("mm on the table (letter x)")
    ax.set_ylabel("mm (letter y)")
    ax.legend(fontsize=8)
    return fig


def export_page(visualizer, name: str, *, directory: str | Path, command: str | None = None,
                wall_time_s: float | None = None, **extra: Any) -> Path:
    """Write ``visualizer.static_html()`` (self-contained: opens from disk, no server) atomically
    to ``directory/name`` with provenance beside it; returns the path."""
    if Path(name).name != name or not name.endswith(".html"):
        raise ValueError(f"page name must be a bare file name ending in .html, got {name!r}")
    path = Path(directory) / name
    html = visualizer.static_html()
    provenance.atomic_write_text(path, html)
    provenance.write_provenance(path, command=command, wall_time_s=wall_time_s,
                                size_bytes=len(html.encode("utf-8")), **extra)
    return path


def default_camera(runs: dict[str, WritingRun], arms: Sequence[ArmDrawing]
                   ) -> tuple[np.ndarray, np.ndarray]:
    """``(position_m, target_m)``: from the front (+y) and above (about 60 degrees), looking at
    the middle of everything written (the training letters and the trails, wherever a pen
    wandered), backing off as that spreads."""
    drawings = {drawing.name: drawing for drawing in arms}
    points = np.concatenate([np.concatenate([run.reference_m, run.pen_tip_m]) + np.asarray(drawings[name].offset_m)
                             for name, run in runs.items()])
    low, high = points.min(axis=0), points.max(axis=0)
    target = (low + high) / 2 + np.array([0.0, -0.03, 0.0])
    extent = float(max(high[0] - low[0], 1.6 * (high[1] - low[1])))
    direction = np.array([0.0, 0.5, 0.866])                 # 60 degrees above the table
    return target + direction * (0.3 + 0.75 * extent), target


STILL_FILL = 0.7          # share of a still panel's side the letters (training letter + trail) fill
CAMERA_FOV_DEG = 75.0     # Meshcat's default camera: vertical field of view
HIDE_CONTROLS_CSS = "<style>.dg.ac, .dg.main { display: none !important; }</style>"   # dat.gui panel


def top_down_camera(run: WritingRun, drawing: ArmDrawing, fill: float = STILL_FILL,
                    aspect: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """``(position_m, target_m)`` straight above (3 degrees off vertical, so "up" in the image
    is away from the robot's front, as :func:`plot_trails` draws the letters) the middle of
    ``run``'s training letter and trail, at the height where their larger side fills ``fill`` of
    a frame of ``aspect`` (width / height) under Meshcat's 75-degree vertical field of view."""
    if not 0 < fill <= 1:
        raise ValueError(f"fill must be in (0, 1], got {fill!r}")
    points = np.concatenate([run.reference_m, run.pen_tip_m]) + np.asarray(drawing.offset_m)
    low, high = points.min(axis=0), points.max(axis=0)
    target = np.array([(low[0] + high[0]) / 2, (low[1] + high[1]) / 2, low[2]])
    visible_per_m = 2 * np.tan(np.radians(CAMERA_FOV_DEG) / 2)           # frame height per metre away
    # the frame at least 3 cm tall: the camera stays 2 cm away, twice its near plane (1 cm)
    needed = max((high[1] - low[1]) / fill, (high[0] - low[0]) / aspect / fill, 0.03)
    distance = needed / visible_per_m
    direction = np.array([0.0, np.sin(np.radians(3.0)), np.cos(np.radians(3.0))])
    return target + direction * distance, target


def _compose_still(panels: list[np.ndarray], titles: list[str], path: Path) -> Path:
    """Side by side, each titled, written atomically as one PNG."""
    import io

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    height, width = panels[0].shape[:2]
    figure = Figure(figsize=(len(panels) * width / 100, height / 100 + 0.7), dpi=100)
    FigureCanvasAgg(figure)
    for index, (panel, title) in enumerate(zip(panels, titles)):
        axis = figure.add_axes([index / len(panels), 0, 1 / len(panels), height / (height + 70)])
        axis.imshow(panel)
        axis.set_axis_off()
        axis.set_title(title, fontsize=9)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=100)
    return provenance.atomic_write_bytes(path, buffer.getvalue())


def write_page(runs: dict[str, WritingRun], arms: Sequence[ArmDrawing], name: str, *,
               directory: str | Path, arm: Ur5Arm | None = None, command: str | None = None, still_png: bool = True,
               camera_position_m: Sequence[float] | None = None,
               camera_target_m: Sequence[float] | None = None, lift_after_m: float = 0.1,
               still_titles: dict[str, str] | None = None, still_size_px: int = 600,
               chromium: str | Path | None = None, **extra: Any) -> list[Path]:
    """Draw ``runs`` (arm name -> run) on ``arms``, animate (ending with the pen lifted
    ``lift_after_m``), export ``directory/name`` (.html) and, with ``still_png``, ``name`` with .png: per arm a
    ``still_size_px`` square panel of the finished letters seen from straight above
    (:func:`top_down_camera`; arms and Meshcat's controls hidden), titled ``still_titles[arm]``
    (default: the arm's label), side by side, rendered by ``chromium`` (None: found on ``PATH``).
    Starts and stops its own Meshcat server. Returns the written paths."""
    start = time.perf_counter()
    arm = load_ur5() if arm is None else arm
    drawings = {drawing.name: drawing for drawing in arms}
    if set(runs) - set(drawings):
        raise ValueError(f"runs for arms {sorted(set(runs) - set(drawings))} that are not drawn")
    if camera_position_m is None or camera_target_m is None:
        default_position, default_target = default_camera(runs, arms)
        camera_position_m = default_position if camera_position_m is None else camera_position_m
        camera_target_m = default_target if camera_target_m is None else camera_target_m
    paths = []
    with meshcat_visualizer() as vis:
        scene = WritingScene(vis, arm, arms)
        scene.draw_robots()
        for arm_name, run in runs.items():
            scene.draw_letters(arm_name, run)
            if drawings[arm_name].label:            # in front of the letter, on the table
                low, high = run.reference_m.min(axis=0), run.reference_m.max(axis=0)
                scene.draw_label(arm_name, drawings[arm_name].label,
                                 [(low[0] + high[0]) / 2, high[1] + 0.03, arm.table_height_m + 1e-3])
        scene.set_camera(camera_position_m, camera_target_m)
        scene.animate(runs, lift_after_m=lift_after_m)
        page = export_page(vis, name, directory=directory, command=command, wall_time_s=time.perf_counter() - start,
                           arms={d.name: d.label for d in arms}, **extra)
        paths.append(page)
        if still_png:
            from meshcat.animation import Animation

            vis.set_animation(Animation(), play=False)           # the still: no animation, last pose
            scene.show_last_step(runs, lift_after_m)
            scene.set_arms_visible(False)                        # the letters, not the arm above them
            panels, titles = [], []
            with tempfile.TemporaryDirectory(prefix="latentpi_still_") as scratch:
                for arm_name, run in runs.items():
                    scene.set_camera(*top_down_camera(run, drawings[arm_name]))
                    still_page = export_page(vis, f"still_{arm_name}.html", directory=Path(scratch),
                                             command=command)
                    html = still_page.read_text()
                    still_page.write_text(html.replace("</head>", HIDE_CONTROLS_CSS + "</head>", 1))
                    shot = render_page_png(still_page, Path(scratch) / f"still_{arm_name}.png", chromium=chromium,
                                           window_size=(still_size_px, still_size_px))
                    panels.append(read_png(shot))
                    titles.append((still_titles or {}).get(arm_name, drawings[arm_name].label or arm_name))
                png = _compose_still(panels, titles, page.with_suffix(".png"))
            provenance.write_provenance(png, command=command, wall_time_s=time.perf_counter() - start,
                                        rendered_from=page.name, renderer=chromium_version(chromium),
                                        **extra)
            paths.append(png)
    return paths
