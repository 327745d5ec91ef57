"""UR5e kinematics, the letter workspace, the waypoint loop, mesh decimation, Meshcat pages.

The browser check (headless Chromium) is in test_ur5_browser.py.
"""

import base64
import dataclasses
import os
import re

import numpy as np
import pytest

from latentpi_lite.context import RunContext
from latentpi_lite.tasks.letters import (
    preprocessing as letters_prep, reading as letters_reading, rollouts as letters_rollouts
)
from latentpi_lite.tasks.ur5 import (
    browser as ur5_browser, kinematics as ur5_kinematics, meshes as ur5_meshes, pages as meshcat_pages,
    scene as ur5_scene, writing as ur5_writing
)

#: The test session's results cache (conftest's folder): Fig. 2's quick models, trained once.
RESULTS = RunContext.from_environment().results_dir


@pytest.fixture(scope="module")
def arm():
    return ur5_kinematics.load_ur5()


@pytest.fixture(scope="module")
def sequences():
    return letters_prep.to_padded_sequences(letters_reading.load_character_trajectories(), letters_reading.PAPER_LETTERS)


@pytest.fixture(scope="module")
def workspace(sequences):
    return ur5_writing.LetterWorkspace.centred_on(sequences)


def _sample(sequences, letter, number=0):
    row = np.flatnonzero(sequences.labels == sequences.letter_key.index(letter))[number]
    return row, int(sequences.lengths[row])


def _written_region(sequences, workspace):
    """Bounding box (lo (3,), hi (3,)) of every training letter mapped onto the table."""
    points = workspace.to_table(sequences.positions[sequences.mask])
    return points.min(axis=0), points.max(axis=0)


# ------------------------------------------------------------------------------------ kinematics

def test_pen_tip_is_the_end_of_the_drawn_pen_cylinder(arm):
    import mujoco

    pen_geom = mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_GEOM, "pen")
    rng = np.random.default_rng(0)
    for qpos in [arm.home_qpos, *rng.uniform(-2, 2, size=(5, 6))]:
        tip, axis = arm.forward(qpos)
        poses = arm.geom_poses(qpos)
        half_length = arm.model.geom_size[pen_geom][1]
        cylinder_end = poses[pen_geom, :3, 3] + half_length * poses[pen_geom, :3, 2]
        np.testing.assert_allclose(tip, cylinder_end, atol=1e-12)
        np.testing.assert_allclose(axis, poses[pen_geom, :3, 2], atol=1e-12)
        assert np.isclose(np.linalg.norm(axis), 1.0)


def test_home_pose_points_the_pen_down_below_the_flange(arm):
    tip, axis = arm.forward(arm.home_qpos)
    np.testing.assert_allclose(axis, ur5_kinematics.DOWN, atol=1e-5)
    # Menagerie's home flange is at z = 0.488 m; the pen adds its 0.12 m straight down
    np.testing.assert_allclose(tip, [-0.134, 0.492, 0.488 - 0.12], atol=1e-3)


def test_jacobians_match_finite_differences(arm):
    qpos = np.array([-1.4, -1.1, 2.0, -2.4, -1.5, 0.3])
    jac_position, jac_rotation = arm.jacobians(qpos)
    step = 1e-6
    for joint in range(6):
        dq = np.zeros(6)
        dq[joint] = step
        (tip_plus, axis_plus), (tip_minus, axis_minus) = arm.forward(qpos + dq), arm.forward(qpos - dq)
        np.testing.assert_allclose((tip_plus - tip_minus) / (2 * step), jac_position[:, joint], atol=1e-7)
        # the pen axis turns with omega: d axis / dq = omega x axis
        _, axis = arm.forward(qpos)
        np.testing.assert_allclose((axis_plus - axis_minus) / (2 * step),
                                   np.cross(jac_rotation[:, joint], axis), atol=1e-7)


def test_ik_reaches_every_point_of_the_letter_workspace(arm, sequences, workspace):
    low, high = _written_region(sequences, workspace)
    assert np.all(high[:2] - low[:2] < 0.15) and np.all(high[:2] - low[:2] > 0.05)  # ~10 cm letters
    margin = np.array([0.01, 0.01, 0.0])
    grid = np.stack(np.meshgrid(*[np.linspace(lo, hi, n) for lo, hi, n in
                                  zip(low - margin, high + margin, (6, 6, 3))], indexing="ij"), -1)
    start = arm.solve_ik(workspace.to_table(np.zeros(3)))
    assert start.success, start.message()
    for target in grid.reshape(-1, 3):
        result = arm.solve_ik(target, start.qpos)
        assert result.success, result.message()
        tip, axis = arm.forward(result.qpos)
        assert np.linalg.norm(tip - target) < 1e-4             # FK(IK(p)) = p within 0.1 mm
        assert np.arccos(np.clip(axis @ ur5_kinematics.DOWN, -1, 1)) < 1e-4
        assert np.all(result.qpos >= arm.joint_lower) and np.all(result.qpos <= arm.joint_upper)


def test_ik_reports_an_unreachable_target(arm):
    result = arm.solve_ik([2.0, 0.0, 0.0])                    # beyond the UR5e's 0.85 m reach
    assert not result.success
    assert result.position_error_m > 1.0
    assert "NOT reached" in result.message() and "2.0" in result.message()
    tip, _ = arm.forward(result.qpos)
    assert np.isclose(np.linalg.norm(tip - [2.0, 0.0, 0.0]), result.position_error_m)


def test_ik_respects_given_joint_limits(arm, workspace):
    target = workspace.to_table(np.zeros(3))
    free = arm.solve_ik(target)
    assert free.success
    lower, upper = arm.joint_lower.copy(), arm.joint_upper.copy()
    lower[2], upper[2] = 0.0, 0.5                    # an elbow range that excludes the solution
    assert not lower[2] <= free.qpos[2] <= upper[2]
    limited = arm.solve_ik(target, joint_lower=lower, joint_upper=upper)
    assert not limited.success
    assert lower[2] <= limited.qpos[2] <= upper[2]
    assert np.all(limited.qpos >= lower) and np.all(limited.qpos <= upper)


def test_pen_up_path_lifts_the_pen_straight_up(arm, workspace):
    start = arm.solve_ik(workspace.to_table([10.0, -5.0, 0.0])).qpos
    tip, _ = arm.forward(start)
    path = arm.pen_up_path(start, lift_m=0.08, n_frames=8)
    assert path.shape == (8, 6)
    for frame, qpos in enumerate(path):
        lifted, axis = arm.forward(qpos)
        np.testing.assert_allclose(lifted, tip + [0, 0, 0.08 * (frame + 1) / 8], atol=1e-6)
        np.testing.assert_allclose(axis, ur5_kinematics.DOWN, atol=1e-5)
    with pytest.raises(ValueError, match="lift_m"):
        arm.pen_up_path(start, lift_m=0.0)


def test_ik_rejects_bad_targets(arm):
    with pytest.raises(ValueError, match="target_m"):
        arm.solve_ik([0.1, 0.2])
    with pytest.raises(ValueError, match="target_m"):
        arm.solve_ik([0.1, np.nan, 0.0])
    with pytest.raises(ValueError, match="qpos"):
        arm.forward(np.zeros(5))


# ------------------------------------------------------------------------------ letter workspace

def test_workspace_map_is_the_documented_affine_map_and_inverts(workspace):
    letter = np.array([[0.0, 0.0, workspace.contact_force], [10.0, -5.0, workspace.contact_force - 20.0]])
    table = workspace.to_table(letter)
    scale, lift = workspace.metres_per_unit, workspace.lift_m_per_unit
    np.testing.assert_allclose(table[0], [*workspace.origin_xy_m, workspace.table_height_m])
    np.testing.assert_allclose(table[1] - table[0], [-10.0 * scale, 5.0 * scale, 20.0 * lift])
    rng = np.random.default_rng(1)
    points = rng.normal(scale=50.0, size=(4, 7, 3))
    np.testing.assert_allclose(workspace.to_letter(workspace.to_table(points)), points, atol=1e-9)


def test_no_training_letter_goes_below_the_table(sequences, workspace):
    low, high = _written_region(sequences, workspace)
    assert low[2] >= workspace.table_height_m - 1e-12
    assert high[2] - low[2] < 0.01                    # the pen lift stays small (< 1 cm)
    centre = (low[:2] + high[:2]) / 2
    np.testing.assert_allclose(centre, (-0.13, 0.45), atol=1e-9)


def test_workspace_rejects_bad_settings():
    with pytest.raises(ValueError, match="metres_per_unit"):
        ur5_writing.LetterWorkspace(metres_per_unit=-1e-3)
    with pytest.raises(ValueError, match="last axis"):
        ur5_writing.LetterWorkspace().to_table(np.zeros((4, 2)))


# ------------------------------------------------------------------------------ the waypoint loop

def test_replayed_letter_is_the_data_letter_within_ik_tolerance(arm, sequences, workspace):
    for letter in ("a", "q"):
        row, length = _sample(sequences, letter)
        run = ur5_writing.write_letter(arm, ur5_writing.ReplayPolicy(sequences.actions[row, : length - 1]), sequences,
                               letter, length, workspace=workspace,
                               reference=sequences.positions[row, :length])
        assert run.qpos.shape == (length, 6) and run.actions.shape == (length - 1, 3)
        # each step adds at most one IK residual (1e-6 m) to the trail
        assert run.trail_error_m().max() < 1e-4
        # the same 0.1 mm in letter units: 0.125 units in x, y; 1 unit of force (0.1 mm of lift)
        per_unit = np.array([workspace.metres_per_unit] * 2 + [workspace.lift_m_per_unit])
        error = np.abs(run.letter_positions - sequences.positions[row, :length]).max(axis=0)
        assert np.all(error < 1e-4 / per_unit)
        seen_error = np.abs(run.observations - sequences.observations[row, :length]).max(axis=0)
        assert np.all(seen_error[:3] < 1e-4 / per_unit / sequences.position_scale.half_range)
        assert np.all(seen_error[3:] == 0)                          # the one-hot is exact
        assert np.all(run.ik_error_m < 1e-6)
        np.testing.assert_allclose(run.waypoints_m, run.pen_tip_m[1:], atol=1e-6)


def test_joint_noise_is_added_to_the_ik_command(arm, sequences, workspace):
    row, length = _sample(sequences, "o")
    length = 30
    sigma = 1e-3
    run = ur5_writing.write_letter(arm, ur5_writing.ReplayPolicy(sequences.actions[row]), sequences, "o", length,
                           workspace=workspace, joint_noise_std=sigma, seed=7)
    draws = np.random.default_rng(7).standard_normal((length - 1, 6))
    for step in range(length - 1):
        # the waypoint is the *measured* pen tip (FK of the noisy joints) + the displacement
        measured = workspace.to_letter(arm.forward(run.qpos[step])[0])
        displacement = sequences.action_scale.denormalise(run.actions[step])
        np.testing.assert_allclose(run.waypoints_m[step], workspace.to_table(measured + displacement),
                                   atol=1e-12)
        command = arm.solve_ik(run.waypoints_m[step], run.qpos[step]).qpos
        np.testing.assert_allclose(run.qpos[step + 1] - command, sigma * draws[step], atol=1e-9)
    again = ur5_writing.write_letter(arm, ur5_writing.ReplayPolicy(sequences.actions[row]), sequences, "o", length,
                             workspace=workspace, joint_noise_std=sigma, seed=7)
    np.testing.assert_array_equal(run.qpos, again.qpos)
    clean = ur5_writing.write_letter(arm, ur5_writing.ReplayPolicy(sequences.actions[row]), sequences, "o", length,
                             workspace=workspace, seed=7)
    drift = np.linalg.norm(run.pen_tip_m[-1] - clean.pen_tip_m[-1])
    assert 1e-4 < drift < 0.05                       # the noise moves the pen, millimetres not metres


def test_loop_raises_on_an_unreachable_waypoint(arm, sequences, workspace):
    wild = np.full((10, 3), 5e3)                           # normalised units: metres off the table
    with pytest.raises(ur5_kinematics.UnreachableTargetError, match="step 0") as caught:
        ur5_writing.write_letter(arm, ur5_writing.ReplayPolicy(wild), sequences, "m", 5, workspace=workspace)
    assert not caught.value.result.success


def test_loop_rejects_bad_arguments(arm, sequences):
    policy = ur5_writing.ReplayPolicy(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="'x'"):
        ur5_writing.write_letter(arm, policy, sequences, "x", 5)
    with pytest.raises(ValueError, match="n_steps"):
        ur5_writing.write_letter(arm, policy, sequences, "a", 1)
    with pytest.raises(ValueError, match="joint_noise_std"):
        ur5_writing.write_letter(arm, policy, sequences, "a", 5, joint_noise_std=-1.0)
    with pytest.raises(ValueError, match=r"\(T >= 1, 3\)"):
        ur5_writing.ReplayPolicy(np.zeros((5, 2)))


def test_reference_letter_mean_medoid_and_sample(sequences):
    rows = np.flatnonzero(sequences.labels == sequences.letter_key.index("m"))
    length = int(sequences.lengths[rows].min())
    manual = sum(sequences.positions[row, :length] for row in rows) / len(rows)
    np.testing.assert_allclose(ur5_writing.reference_letter(sequences, "m", "mean"), manual)
    np.testing.assert_array_equal(ur5_writing.reference_letter(sequences, "m", sample=2),
                                  sequences.positions[rows[2], :length])
    distances = [np.mean([np.linalg.norm(sequences.positions[row, t] - manual[t]) for t in range(length)])
                 for row in rows]
    np.testing.assert_array_equal(ur5_writing.reference_letter(sequences, "m"),
                                  sequences.positions[rows[int(np.argmin(distances))], :length])
    with pytest.raises(ValueError, match="out of range"):
        ur5_writing.reference_letter(sequences, "m", sample=len(rows))


# ----------------------------------------------------------------------------------- decimation

def test_decimation_merges_a_cell_exactly():
    vertices = np.array([[0.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0], [0.1, 0.1, 0]])
    faces = np.array([[0, 1, 2], [3, 1, 2], [0, 3, 1]])
    new_vertices, new_faces, vertex_map = ur5_meshes.decimate_mesh(vertices, faces, cell_size_m=0.5)
    # vertices 0 and 3 share a cell -> merged at their mean; face [0, 3, 1] collapses; the other
    # two become the same face and are kept once
    np.testing.assert_allclose(new_vertices, [[0.05, 0.05, 0], [0, 1.0, 0], [1.0, 0, 0]])
    np.testing.assert_array_equal(vertex_map, [0, 2, 1, 0])
    np.testing.assert_array_equal(new_faces, [[0, 2, 1]])


def test_decimated_ur5_meshes_stay_within_a_few_mm(arm):
    from scipy.spatial import cKDTree

    model, cell = arm.model, 0.003
    mesh = int(np.argmax(model.mesh_vertnum))                     # the largest mesh
    start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
    vertices = model.mesh_vert[start:start + count].astype(np.float64)
    faces = model.mesh_face[model.mesh_faceadr[mesh]: model.mesh_faceadr[mesh] + model.mesh_facenum[mesh]]
    new_vertices, new_faces, vertex_map = ur5_meshes.decimate_mesh(vertices, faces, cell)
    assert len(new_faces) < 0.5 * len(faces)
    bound = np.sqrt(3) * cell
    kept = vertex_map >= 0
    assert kept.mean() > 0.95
    assert np.linalg.norm(vertices[kept] - new_vertices[vertex_map[kept]], axis=1).max() <= bound
    # both ways: the original surface is near the new vertices and vice versa
    assert cKDTree(new_vertices).query(vertices)[0].max() <= 2 * bound
    assert cKDTree(vertices).query(new_vertices)[0].max() <= bound
    # the surfaces (not only the vertices): a sampled two-sided Hausdorff distance of a few mm
    rng = np.random.default_rng(0)
    original = _surface_samples(vertices, faces, 40_000, rng)
    decimated = _surface_samples(new_vertices, new_faces, 200_000, rng)
    spacing = cKDTree(decimated).query(_surface_samples(new_vertices, new_faces, 2_000, rng))[0].max()
    assert cKDTree(decimated).query(original)[0].max() <= 2 * bound + spacing
    assert cKDTree(original).query(decimated[:40_000])[0].max() <= 2 * bound + spacing + 1e-3


def _surface_samples(vertices, faces, n, rng):
    """``n`` points uniform by area on the triangles ``vertices[faces]``."""
    corners = vertices[faces]                                             # (F, 3, 3)
    areas = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    chosen = rng.choice(len(faces), size=n, p=areas / areas.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    a, b, c = corners[chosen, 0], corners[chosen, 1], corners[chosen, 2]
    return a + u[:, None] * (b - a) + v[:, None] * (c - a)


def test_decimation_rejects_bad_meshes():
    with pytest.raises(ValueError, match="faces index"):
        ur5_meshes.decimate_mesh(np.zeros((3, 3)), np.array([[0, 1, 3]]), 0.01)
    with pytest.raises(ValueError, match="cell_size_m"):
        ur5_meshes.decimate_mesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), 0.0)


def test_visual_geoms_cover_the_arm_pen_and_table(arm):
    geoms = ur5_meshes.visual_geoms(arm)
    kinds = [geom.kind for geom in geoms]
    assert kinds.count("mesh") == arm.model.nmesh and kinds.count("cylinder") == 1 and kinds.count("box") == 1
    colours = {tuple(np.round(geom.rgba, 3)) for geom in geoms if geom.kind == "mesh"}
    assert (0.49, 0.678, 0.8, 1.0) in colours                    # the MJCF's "urblue" material
    assert sum(len(geom.faces) for geom in geoms if geom.kind == "mesh") < 60_000
    # each geom's drawn pose (body pose @ local pose) is MuJoCo's own geom pose
    qpos = np.array([-1.4, -1.1, 2.0, -2.4, -1.5, 0.3])
    bodies, world = arm.body_poses(qpos), arm.geom_poses(qpos)
    import mujoco

    for geom in geoms:
        index = mujoco.mj_name2id(arm.model, mujoco.mjtObj.mjOBJ_GEOM, geom.name)
        if index < 0:                                    # unnamed Menagerie geoms: match by pose
            drawn = bodies[geom.body] @ geom.local_pose
            assert np.min(np.abs(world - drawn).reshape(len(world), -1).max(axis=1)) < 1e-9
        else:
            np.testing.assert_allclose(bodies[geom.body] @ geom.local_pose, world[index], atol=1e-9)


# ------------------------------------------------------------------------------- Meshcat server

def _process_gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # a zombie still answers kill(0) until reaped; meshcat_visualizer waits, so this means alive
    return False


def test_meshcat_server_is_stopped_even_after_an_error():
    with pytest.raises(RuntimeError, match="boom"):
        with ur5_scene.meshcat_visualizer() as vis:
            process = vis.window.server_proc
            assert process.poll() is None
            raise RuntimeError("boom")
    assert process.poll() is not None and _process_gone(process.pid)


def _page_commands(html):
    """Decode the msgpack commands a static Meshcat page replays."""
    import umsgpack

    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html)
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]


def test_exported_page_replays_the_run(arm, sequences, workspace, tmp_path):
    row, _ = _sample(sequences, "a")
    run = ur5_writing.write_letter(arm, ur5_writing.ReplayPolicy(sequences.actions[row]), sequences, "a", 9,
                           workspace=workspace)
    with ur5_scene.meshcat_visualizer() as vis:
        process = vis.window.server_proc
        scene = ur5_scene.WritingScene(vis, arm, [ur5_scene.ArmDrawing("pi")], steps_per_chunk=4)
        scene.draw_robots()
        scene.draw_letters("pi", run)
        scene.set_camera([0.0, 1.0, 0.6], [-0.13, 0.45, 0.0])
        scene.animate({"pi": run})
        page = meshcat_pages.export_page(vis, "06_ur5_test.html", directory=tmp_path, command="pytest")
    assert process.poll() is not None
    html = page.read_text()
    assert page.stat().st_size < 5e6
    assert "MeshCat.Viewer" in html and "127.0.0.1" not in html and "<script src" not in html
    assert (tmp_path / "06_ur5_test.html.provenance.json").is_file()
    commands = _page_commands(html)
    animations = [c for c in commands if c["type"] == "set_animation"]
    assert len(animations) == 1
    clips = {entry["path"]: entry["clip"] for entry in animations[0]["animations"]}
    # the pen body's animated positions are the computed FK poses, one key per step
    track = next(t for t in clips["/meshcat/writing/pi/pen"]["tracks"] if t["name"] == ".position")
    assert [key["time"] for key in track["keys"]] == list(range(9))
    expected = [arm.body_poses(q)["pen"][:3, 3] for q in run.qpos]
    np.testing.assert_allclose([key["value"] for key in track["keys"]], expected, atol=1e-9)
    # 8 steps in chunks of 4: two trail pieces, shown at steps 4 and 8
    for chunk, shown_at in (("000", 4), ("001", 8)):
        visible = clips[f"/meshcat/writing/pi/trail/{chunk}"]["tracks"][0]["keys"]
        assert [(k["time"], k["value"]) for k in visible] == [(0, False), (shown_at, True)]
    meshes = [c for c in commands if c["type"] == "set_object"
              and c["object"]["geometries"] and c["object"]["geometries"][0]["type"] == "BufferGeometry"
              and "index" in c["object"]["geometries"][0]["data"]]
    assert len(meshes) == arm.model.nmesh


# ---------------------------------------------------------------------- the experiment (models)

def test_ur5_settings_reject_bad_values():
    from latentpi_lite.experiments.ur5 import pages as experiments_ur5

    with pytest.raises(ValueError, match="joint_noise_std"):
        experiments_ur5.ur5_settings("quick", joint_noise_std=-0.1)
    with pytest.raises(ValueError, match="letters"):
        experiments_ur5.ur5_settings("quick", letters=("ab",))
    with pytest.raises(ValueError, match="n_steps"):
        experiments_ur5.ur5_settings("quick", n_steps=1)
    assert experiments_ur5.ur5_settings("quick").letters == ("a",)            # quick profile: one letter


def test_models_are_loaded_from_and_saved_to_the_results_folder_given(sequences, tmp_path):
    """The loader and the job it runs use the folder they are handed, whatever the settings' profile."""
    from latentpi_lite.experiments.letters import settings as letters_settings
    from latentpi_lite.experiments.letters import job as letters_job
    from latentpi_lite.experiments.ur5 import pages as experiments_ur5

    fig2 = dataclasses.replace(letters_settings.fig2_settings("quick"), profile="full")   # quick sizes, full's name
    trainer = experiments_ur5.trained_letter_models(fig2, tmp_path / "mine", sequences, heads=("p",))["p"]
    job = experiments_ur5.fig2_job(fig2, "p", 0)
    saved = letters_job.letter_model_path(job, tmp_path / "mine")
    assert saved.is_file() and trainer.model_config.head == "p"
    assert sorted(path.name for path in tmp_path.iterdir()) == ["mine"]


def test_trained_models_are_cached_and_write_deterministic_runs(arm, sequences):
    import torch

    from latentpi_lite.experiments.ur5 import pages as experiments_ur5

    from latentpi_lite.experiments.letters import settings as letters_settings
    from latentpi_lite.experiments.letters import job as letters_job

    fig2 = letters_settings.fig2_settings("quick")
    trainers = experiments_ur5.trained_letter_models(fig2, RESULTS, sequences)
    assert set(trainers) == {"pi", "p"}
    assert trainers["pi"].model_config.head == "pi" and trainers["p"].model_config.head == "p"
    assert trainers["pi"].model_config.use_lstm and trainers["pi"].model_config.obs_dim == 7
    for head in ("pi", "p"):                  # where Fig. 2's job for that head and seed keeps its model
        assert letters_job.letter_model_path(experiments_ur5.fig2_job(fig2, head, 0), RESULTS).is_file()
    again = experiments_ur5.trained_letter_models(fig2, RESULTS, sequences)         # loaded, not trained
    for head in ("pi", "p"):
        for name, tensor in trainers[head].model.state_dict().items():
            assert torch.equal(tensor, again[head].model.state_dict()[name]), name
    settings = experiments_ur5.ur5_settings("quick", letters=("o",), n_steps=12, joint_noise_std=1e-3)
    runs = experiments_ur5.write_runs("o", trainers, sequences, settings, arm)
    rerun = experiments_ur5.write_runs("o", again, sequences, settings, arm)
    for head in ("pi", "p"):
        assert runs[head].qpos.shape == (12, 6) and runs[head].reference_m.shape == (12, 3)
        np.testing.assert_array_equal(runs[head].qpos, rerun[head].qpos)
        # the policy saw the letter's one-hot and the pen position it measured
        np.testing.assert_array_equal(runs[head].observations[:, 3:], np.tile([0, 0, 1, 0], (12, 1)))
    assert not np.array_equal(runs["pi"].actions, runs["p"].actions)
    summary = experiments_ur5.run_summary(runs)
    assert summary["pi"]["n_steps"] == 12 and summary["p"]["max_ik_residual_mm"] < 1e-3


def test_chromium_lookup_and_render_arguments_fail_clearly(tmp_path, monkeypatch):
    with pytest.raises(FileNotFoundError, match="no-such-browser"):
        ur5_browser.find_chromium(tmp_path / "no-such-browser")
    ctx = RunContext.from_environment(environ={"LATENTPI_CHROMIUM": str(tmp_path / "no-such-browser"),
                                               "LATENTPI_FIGURES_DIR": str(tmp_path / "f"),
                                               "LATENTPI_RESULTS_DIR": str(tmp_path / "r")})
    with pytest.raises(FileNotFoundError, match="no-such-browser"):
        ur5_browser.find_chromium(ctx.chromium)                          # the entry point reads $LATENTPI_CHROMIUM
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="apt-get install -y --no-install-recommends chromium"):
        ur5_browser.find_chromium()
    with pytest.raises(ValueError, match="exactly one"):
        ur5_browser.render_page_png(tmp_path / "page.html", tmp_path / "shot.png", virtual_time_budget_ms=None)
    with pytest.raises(FileNotFoundError, match="page.html"):
        ur5_browser.render_page_png(tmp_path / "page.html", tmp_path / "shot.png")


def test_robot_loop_matches_the_letter_rollout_of_the_same_model(arm, sequences):
    """Without noise the arm is the letters module's plant (the pen moves by the displacement),
    up to the IK residuals: both closed loops with the same trained model write the same letter."""
    from latentpi_lite.experiments.letters import settings as letters_settings
    from latentpi_lite.experiments.ur5 import pages as experiments_ur5

    trainers = experiments_ur5.trained_letter_models(letters_settings.fig2_settings("quick"), RESULTS, sequences)
    settings = experiments_ur5.ur5_settings("quick", letters=("q",), n_steps=30, joint_noise_std=0.0)
    runs = experiments_ur5.write_runs("q", trainers, sequences, settings, arm)
    for head, trainer in trainers.items():
        rollout = letters_rollouts.rollout_letter(experiments_ur5.deployed_policy(trainer, letters_settings.fig2_settings("quick")), sequences, "q", 30,
                                         n_rollouts=1)
        deviation = np.abs(runs[head].letter_positions - rollout.positions[0]).max()
        assert deviation < 0.05, (head, deviation)          # data units; a pen step is ~1.2
        np.testing.assert_allclose(runs[head].actions, rollout.actions[0, :-1], atol=0.05)
