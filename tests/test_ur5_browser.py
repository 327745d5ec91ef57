"""An exported UR5 page renders the robot in a real browser (headless Chromium).

Chromium must be installed (Debian's ``chromium``; ``make test`` installs it when it can): without it these tests
fail, saying so, rather than skip, because the pages are the deliverable.
"""

import json

import numpy as np
import pytest

from latentpi_lite.context import RunContext
from latentpi_lite.tasks.letters import preprocessing as letters_prep, reading as letters_reading
from latentpi_lite.tasks.ur5 import (
    browser as ur5_browser, kinematics as ur5_kinematics, pages as meshcat_pages, scene as ur5_scene,
    writing as ur5_writing
)

CAMERA = dict(position_m=[-0.13, 0.75, 0.55], target_m=[-0.13, 0.35, 0.2])


@pytest.fixture(scope="module")
def chromium():
    try:
        return ur5_browser.find_chromium(RunContext.from_environment().chromium)   # $LATENTPI_CHROMIUM, else PATH
    except FileNotFoundError as error:
        pytest.fail(f"headless Chromium is required for the UR5 page checks: {error}")


@pytest.fixture(scope="module")
def short_runs():
    sequences = letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(), letters_reading.PAPER_LETTERS)
    row = int(np.flatnonzero(sequences.labels == sequences.letter_key.index("o"))[0])
    arm = ur5_kinematics.load_ur5()
    run = ur5_writing.write_letter(arm, ur5_writing.ReplayPolicy(sequences.actions[row]), sequences, "o", 40)
    return arm, run


def _screenshot_of_scene(tmp_path, name, arm, run, with_arm=True):
    """Export the scene of ``run`` (the arm at its last pose, table, letters) and screenshot it;
    ``with_arm=False`` removes the arm's bodies, leaving the same scene without the robot."""
    with ur5_scene.meshcat_visualizer() as vis:
        scene = ur5_scene.WritingScene(vis, arm, [ur5_scene.ArmDrawing("pi")])
        scene.draw_robots(run.qpos[-1])
        scene.draw_letters("pi", run, trail_visible=True)
        if not with_arm:
            for body in (*arm.moving_bodies, "base"):
                scene.root["pi"][body].delete()
        scene.set_camera(CAMERA["position_m"], CAMERA["target_m"])
        page = meshcat_pages.export_page(vis, f"{name}.html", directory=tmp_path, command="pytest")
    png = ur5_browser.render_page_png(page, tmp_path / f"{name}.png", chromium=RunContext.from_environment().chromium)
    return ur5_browser.read_png(png)


def _neutral_fraction(image):
    """Share of grey pixels (channels within 0.06): the arm's black, grey and white parts; the
    background gradient is blue and the table brown."""
    return float(((image.max(axis=-1) - image.min(axis=-1)) < 0.06).mean())


def test_exported_page_shows_the_robot_not_a_blank_page(chromium, short_runs, tmp_path):
    arm, run = short_runs
    robot = _screenshot_of_scene(tmp_path, "robot", arm, run)
    without = _screenshot_of_scene(tmp_path, "without_arm", arm, run, with_arm=False)
    assert robot.shape == without.shape == (600, 800, 3)
    below_menu = slice(30, None)                        # Meshcat's "Open Controls" bar is grey
    # where the arm stands (the middle columns, above the pen) the two pages differ widely
    arm_region = (slice(30, 420), slice(220, 450))
    changed = np.abs(robot[arm_region] - without[arm_region]).max(axis=-1) > 0.1
    assert changed.mean() > 0.3, changed.mean()
    assert _neutral_fraction(robot[below_menu]) > 0.05
    assert _neutral_fraction(without[below_menu]) < 0.005
    # outside the arm's columns the scene is the same (same camera, same table)
    np.testing.assert_allclose(robot[450:, :100], without[450:, :100], atol=0.02)


def test_ur5_pages_write_each_letter_page_and_its_still(chromium, tmp_path, monkeypatch):
    from latentpi_lite.experiments.ur5 import pages as experiments_ur5

    from latentpi_lite.context import RunContext

    ctx = RunContext("quick", tmp_path, RunContext.from_environment().results_dir, command="pytest", chromium=chromium)
    settings = experiments_ur5.ur5_settings("quick", n_steps=100)               # quick: the letter a
    paths = experiments_ur5.ur5_pages(ctx, settings=settings).files
    assert [p.name for p in paths] == ["06_ur5_a.html", "06_ur5_a.png"]
    for path in paths:
        record = json.loads(path.with_name(path.name + ".provenance.json").read_text())
        assert record["command"] == "pytest" and record["letter"] == "a"
        assert set(record["summary"]) == {"pi", "p"}
    assert paths[0].stat().st_size < 5e6
    # The still: one 600 x 600 panel per head under a 70-pixel title strip, PI left, P right,
    # seen from above, zoomed so the letters (grey training letter + trail) fill >= 30 % of it.
    still = ur5_browser.read_png(paths[1])
    assert still.shape == (670, 1200, 3)
    record = json.loads(paths[1].with_name(paths[1].name + ".provenance.json").read_text())
    for head in ("pi", "p"):
        assert record["summary"][head]["letter_height_mm"] > 0
        assert record["summary"][head]["mean_distance_over_letter_size"] >= 0
    for panel in (still[70:, :600], still[70:, 600:]):
        inked = (panel.max(axis=-1) - panel.min(axis=-1) < 0.06) & (panel.max(axis=-1) < 0.8)   # grey dots
        inked |= (panel[..., 2] > panel[..., 0] + 0.3) | (panel[..., 0] > panel[..., 2] + 0.5)  # blue / orange
        rows, columns = np.flatnonzero(inked.any(axis=1)), np.flatnonzero(inked.any(axis=0))
        extent = max(rows[-1] - rows[0], columns[-1] - columns[0]) / 600
        assert extent >= 0.3, extent
        assert (panel[:30].max(axis=-1) < 0.2).mean() < 0.01         # no Meshcat control bar
    # the committed page itself (animated) renders the arms too, mid-animation
    animated = ur5_browser.read_png(ur5_browser.render_page_png(paths[0], tmp_path / "animated.png", chromium=chromium,
                                                virtual_time_budget_ms=None, wait_ms=8000))
    assert _neutral_fraction(animated[30:]) > 0.05
