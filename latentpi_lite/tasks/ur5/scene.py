"""The Meshcat scene of the writing arms: the server's lifetime, the drawing, the animation.

:class:`WritingScene` draws one or more arms side by side (each with its table, the training
letter in grey, the pen trail in colour and a label on the table) as
:class:`meshcat.geometry.TriangularMeshGeometry` with flat shading (no normals to send), and
:meth:`WritingScene.animate` builds a :class:`meshcat.animation.Animation` (the arm's bodies
follow the run, one frame per step; the trail appears as it is written; at the end the pen can
lift so the letter shows). :func:`meshcat_visualizer` starts Meshcat's server and always stops it
(:func:`start_visualizer` / :func:`stop_visualizer` for a notebook's live viewer).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from latentpi_lite.tasks.ur5.kinematics import Ur5Arm
from latentpi_lite.tasks.ur5.meshes import visual_geoms
from latentpi_lite.tasks.ur5.writing import WritingRun

TRAIL_CLEARANCE_M = 5e-4               # trail points below the table top are drawn this far above it


def start_visualizer():
    """A :class:`meshcat.Visualizer` with its own zmq server subprocess (its URL is not printed).

    Stop it with :func:`stop_visualizer` (or use :func:`meshcat_visualizer`, which always does):
    meshcat 0.3.2's ``Visualizer.close`` calls a method its window lacks.
    """
    import warnings

    with warnings.catch_warnings():              # meshcat's server module imports a deprecated zmq API
        warnings.simplefilter("ignore", DeprecationWarning)
        import meshcat
        import meshcat.servers.zmqserver  # noqa: F401

    with contextlib.redirect_stdout(None):       # meshcat prints its URL; pages are what we keep
        return meshcat.Visualizer()


@contextlib.contextmanager
def meshcat_visualizer() -> Iterator[Any]:
    """``with meshcat_visualizer() as vis:`` -- :func:`start_visualizer`, stopped on exit."""
    visualizer = start_visualizer()
    try:
        yield visualizer
    finally:
        stop_visualizer(visualizer)


def stop_visualizer(visualizer) -> None:
    """Kill the visualizer's server process (if it started one) and wait for it to exit."""
    process = getattr(visualizer.window, "server_proc", None)
    if process is not None and process.poll() is None:
        process.kill()
        process.wait(timeout=10)
    with contextlib.suppress(Exception):
        visualizer.window.zmq_socket.close(linger=0)


def visualizer_running(visualizer) -> bool:
    """Whether the visualizer's own server process is still alive."""
    process = getattr(visualizer.window, "server_proc", None)
    return process is not None and process.poll() is None


def _rgb_int(rgba: np.ndarray) -> int:
    red, green, blue = (np.clip(np.asarray(rgba[:3]), 0, 1) * 255).round().astype(int)
    return int(red) << 16 | int(green) << 8 | int(blue)


def _trail_points(points: np.ndarray, per_step: int) -> np.ndarray:
    """Linearly interpolate ``per_step`` points per segment of ``points (N, 3)``: ``(.., 3)``."""
    if len(points) < 2:
        return points.copy()
    fractions = np.arange(per_step) / per_step
    starts, ends = points[:-1], points[1:]
    dense = starts[:, None] + fractions[None, :, None] * (ends - starts)[:, None]
    return np.concatenate([dense.reshape(-1, 3), points[-1:]])


@dataclass
class ArmDrawing:
    """Where one arm of a :class:`WritingScene` is drawn: its Meshcat path and offset (metres)."""

    name: str
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    trail_rgba: tuple[float, float, float, float] = (0.1, 0.35, 0.9, 1.0)
    label: str = ""


class WritingScene:
    """One or more UR5e arms side by side in a Meshcat scene, each writing its :class:`WritingRun`.

    Meshcat tree: ``/writing/<arm>/<body>/<geom>`` (each body's group moves with MuJoCo's body pose,
    each geom hangs at its MuJoCo ``geom_pos``/``geom_quat``), ``/writing/<arm>/reference``
    (the training letter, grey dots), ``/writing/<arm>/trail/<k>`` (the pen trail in chunks of
    ``steps_per_chunk`` steps, made visible as the animation reaches them).
    """

    def __init__(self, visualizer, arm: Ur5Arm, arms: Sequence[ArmDrawing], *,
                 cell_size_m: float = 0.003, steps_per_chunk: int = 4, trail_dot_m: float = 0.0025,
                 reference_dot_m: float = 0.002, fps: int = 30) -> None:
        if not arms:
            raise ValueError("need at least one ArmDrawing")
        names = [drawing.name for drawing in arms]
        if len(set(names)) != len(names) or any(not n or "/" in n for n in names):
            raise ValueError(f"arm names must be unique, non-empty and without '/', got {names}")
        if steps_per_chunk < 1:
            raise ValueError(f"steps_per_chunk must be >= 1, got {steps_per_chunk}")
        self.vis, self.arm, self.arms = visualizer, arm, list(arms)
        self.root = visualizer["writing"]     # everything we draw; moved so the camera target is 0
        self.cell_size_m, self.steps_per_chunk, self.fps = cell_size_m, int(steps_per_chunk), int(fps)
        self.trail_dot_m, self.reference_dot_m = trail_dot_m, reference_dot_m
        self._n_chunks: dict[str, int] = {}

    # --------------------------------------------------------------------------- scene setup
    def draw_robots(self, qpos: Any = None) -> None:
        """Send every arm's meshes, pen and table, posed at ``qpos`` (default: home)."""
        import meshcat.geometry as g
        import meshcat.transformations as tf

        qpos = self.arm.home_qpos if qpos is None else qpos
        for drawing in self.arms:
            root = self.root[drawing.name]
            root.set_transform(tf.translation_matrix(drawing.offset_m))
            for geom in visual_geoms(self.arm, self.cell_size_m):
                material = g.MeshPhongMaterial(color=_rgb_int(geom.rgba), flatShading=True,
                                               opacity=float(geom.rgba[3]))
                if geom.kind == "mesh":
                    shape = g.TriangularMeshGeometry(geom.vertices, geom.faces)
                    local = geom.local_pose
                elif geom.kind == "cylinder":       # three.js cylinders run along y, MuJoCo's along z
                    shape = g.Cylinder(height=2 * float(geom.size[1]), radius=float(geom.size[0]))
                    local = geom.local_pose @ tf.rotation_matrix(np.pi / 2, [1, 0, 0])
                else:
                    shape = g.Box(list(2 * geom.size))
                    local = geom.local_pose
                node = root[geom.body][geom.name]
                node.set_object(shape, material)
                node.set_transform(local)
            self.set_pose(drawing.name, qpos)

    def set_pose(self, arm_name: str, qpos: Any) -> None:
        for body, pose in self.arm.body_poses(qpos).items():
            self.root[arm_name][body].set_transform(pose)

    def draw_letters(self, arm_name: str, run: WritingRun, *, trail_visible: bool = False) -> None:
        """The grey training letter and the (initially hidden) pen trail of ``run``.

        Both are drawn where the pen tip is, except that points below the table top (the
        simulation has no contact, so joint noise can push the pen into the table) are drawn
        ``TRAIL_CLEARANCE_M`` above it, where they can be seen.
        """
        import meshcat.geometry as g

        drawing = self._drawing(arm_name)
        lowest = self.arm.table_height_m + TRAIL_CLEARANCE_M
        reference = _trail_points(np.maximum(run.reference_m, [-np.inf, -np.inf, lowest]), 3).T
        self.root[arm_name]["reference"].set_object(g.PointCloud(
            reference, np.full_like(reference, 0.45), size=self.reference_dot_m))
        n_chunks = int(np.ceil((len(run.pen_tip_m) - 1) / self.steps_per_chunk))
        trail_colour = np.asarray(drawing.trail_rgba[:3], dtype=np.float64)
        for chunk in range(n_chunks):
            first = chunk * self.steps_per_chunk
            segment = run.pen_tip_m[first: first + self.steps_per_chunk + 1]
            segment = np.maximum(segment, [-np.inf, -np.inf, lowest])
            points = _trail_points(segment, 4).T
            node = self.root[arm_name]["trail"][f"{chunk:03d}"]
            node.set_object(g.PointCloud(points, np.tile(trail_colour[:, None], (1, points.shape[1])),
                                         size=self.trail_dot_m))
            node.set_property("visible", bool(trail_visible))
        self._n_chunks[arm_name] = n_chunks

    def draw_label(self, arm_name: str, text: str, center_m: Sequence[float], width_m: float = 0.12) -> None:
        """A flat text label lying on the table at ``center_m`` (world metres, before the arm's
        offset), readable from the front of the robot: a thin box textured with the text (Meshcat
        has no text geometry), rendered by matplotlib."""
        import io

        import matplotlib.image
        import meshcat.geometry as g
        import meshcat.transformations as tf
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        if not text:
            raise ValueError("label text is empty")
        aspect = 4.0                                    # width : height of the label
        figure = Figure(figsize=(aspect, 1.0), dpi=100)
        canvas = FigureCanvasAgg(figure)
        figure.text(0.5, 0.5, text, ha="center", va="center", fontsize=48, color="0.1")
        figure.patch.set_alpha(0.0)
        canvas.draw()
        pixels = np.asarray(canvas.buffer_rgba())
        buffer = io.BytesIO()
        matplotlib.image.imsave(buffer, pixels, format="png")
        # front faces only: through the transparent texture the bottom face would show mirrored
        material = g.MeshBasicMaterial(map=g.ImageTexture(g.PngImage(buffer.getvalue())),
                                       transparent=True, side=0)
        node = self.root[self._drawing(arm_name).name]["label"]
        node.set_object(g.Box([width_m, width_m / aspect, 1e-4]), material)
        # turned half a turn about z so the text's top points away from the front (+y) viewer
        node.set_transform(tf.translation_matrix(np.asarray(center_m, dtype=np.float64))
                           @ tf.rotation_matrix(np.pi, [0, 0, 1]))

    def set_camera(self, position_m: Sequence[float], target_m: Sequence[float]) -> None:
        """Look from ``position_m`` at ``target_m`` (world metres); hide the grid and axes.

        Meshcat's orbit controls always look at the viewer's origin, so the drawing (``/writing``)
        is shifted by ``-target_m`` and the camera placed at ``position_m - target_m``.
        """
        import meshcat.transformations as tf

        target = np.asarray(target_m, dtype=np.float64)
        offset = np.asarray(position_m, dtype=np.float64) - target
        self.root.set_transform(tf.translation_matrix(-target))
        # the camera's "rotated" frame is three.js's y-up: world (x, y, z) = (x_r, -z_r, y_r)
        self.vis["/Cameras/default/rotated/<object>"].set_property(
            "position", [float(offset[0]), float(offset[2]), float(-offset[1])])
        self.vis["/Grid"].set_property("visible", False)
        self.vis["/Axes"].set_property("visible", False)

    def set_arms_visible(self, visible: bool) -> None:
        """Show or hide every arm's moving links and pen (the table and the letters stay), e.g. for
        a top-down still of the letters that the lifted arm would cover."""
        for drawing in self.arms:
            for body in self.arm.moving_bodies:
                self.root[drawing.name][body].set_property("visible", bool(visible))

    def _drawing(self, arm_name: str) -> ArmDrawing:
        for drawing in self.arms:
            if drawing.name == arm_name:
                return drawing
        raise ValueError(f"no arm named {arm_name!r}; arms: {[d.name for d in self.arms]}")

    # ----------------------------------------------------------------------------- animation
    def animate(self, runs: dict[str, WritingRun], *, play: bool = True, lift_after_m: float = 0.0):
        """One :class:`meshcat.animation.Animation` of all ``runs`` (arm name -> run), frame = step.

        Bodies follow each run's ``qpos``; trail chunk ``k`` (drawn by :meth:`draw_letters`)
        is hidden until the step that completes it. With ``lift_after_m > 0`` the animation ends
        with the pen lifted straight up that far (:meth:`Ur5Arm.pen_up_path`, 15 more frames), so
        the finished letter is not hidden under the pen. Returns the animation (already sent).
        """
        from meshcat.animation import Animation

        animation = Animation(default_framerate=self.fps)
        for arm_name, run in runs.items():
            self._drawing(arm_name)
            if arm_name not in self._n_chunks:
                raise ValueError(f"call draw_letters({arm_name!r}, run) before animate")
            frames = run.qpos
            if lift_after_m > 0:
                frames = np.concatenate([frames, self.arm.pen_up_path(run.qpos[-1], lift_after_m)])
            for step, qpos in enumerate(frames):
                poses = self.arm.body_poses(qpos)
                with animation.at_frame(self.root, step) as frame:
                    for body in self.arm.moving_bodies:
                        frame[arm_name][body].set_transform(poses[body])
            for chunk in range(self._n_chunks[arm_name]):
                done = min((chunk + 1) * self.steps_per_chunk, len(run.qpos) - 1)
                node = f"{chunk:03d}"
                with animation.at_frame(self.root, 0) as frame:
                    frame[arm_name]["trail"][node].set_property("visible", "boolean", False)
                with animation.at_frame(self.root, done) as frame:
                    frame[arm_name]["trail"][node].set_property("visible", "boolean", True)
        self.vis.set_animation(animation, play=play)
        return animation

    def show_last_step(self, runs: dict[str, WritingRun], lift_after_m: float = 0.0) -> None:
        """Pose every arm at its run's last step (the pen lifted by ``lift_after_m``, as at the end
        of :meth:`animate`) with the whole trail shown: the still."""
        for arm_name, run in runs.items():
            qpos = run.qpos[-1] if lift_after_m <= 0 else self.arm.pen_up_path(run.qpos[-1], lift_after_m)[-1]
            self.set_pose(arm_name, qpos)
            for chunk in range(self._n_chunks[arm_name]):
                self.root[arm_name]["trail"][f"{chunk:03d}"].set_property("visible", True)
