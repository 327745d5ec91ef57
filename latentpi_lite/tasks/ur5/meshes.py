"""The arm's visual geoms for Meshcat, meshes decimated by vertex clustering.

Meshes come from MuJoCo's ``mesh_vert`` / ``mesh_face`` (MuJoCo has already put them in their geom
frames) and are decimated by :func:`decimate_mesh` (3 mm cells by default: the page stays small
enough to commit); :func:`visual_geoms` lists what :class:`~latentpi_lite.tasks.ur5.scene.WritingScene`
draws, in the MJCF's material colours.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from latentpi_lite.tasks.ur5.kinematics import Ur5Arm


def decimate_mesh(vertices: Any, faces: Any, cell_size_m: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertex-clustering decimation: merge all vertices in each ``cell_size_m`` grid cube.

    ============ ============ ===================================================================
    vertices     ``(V, 3)``   metres
    faces        ``(F, 3)``   int vertex indices
    returns      tuple        ``(new_vertices (V', 3), new_faces (F', 3), vertex_map (V,))``
    ============ ============ ===================================================================

    Each cluster is replaced by the mean of its vertices (inside the cell, so no vertex moves more
    than the cell's diagonal, ``sqrt(3) * cell_size_m``). Faces whose corners fall into fewer than
    three clusters are dropped, and so are repeated faces; vertices no face uses are removed.
    ``vertex_map[i]`` is the new index of old vertex ``i`` (-1 if its cluster ended up unused).
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(vertices) == 0:
        raise ValueError(f"vertices must be (V >= 1, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or not np.issubdtype(faces.dtype, np.integer):
        raise ValueError(f"faces must be integer (F, 3), got {faces.dtype} {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError(f"faces index {faces.min()}..{faces.max()}, vertices has {len(vertices)}")
    if not (np.isfinite(cell_size_m) and cell_size_m > 0):
        raise ValueError(f"cell_size_m must be positive, got {cell_size_m!r}")
    cells = np.floor(vertices / cell_size_m).astype(np.int64)
    _, cluster, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    cluster = cluster.reshape(-1)
    centroids = np.zeros((len(counts), 3))
    np.add.at(centroids, cluster, vertices)
    centroids /= counts[:, None]
    clustered = cluster[faces]                                              # (F, 3)
    distinct = ((clustered[:, 0] != clustered[:, 1]) & (clustered[:, 1] != clustered[:, 2])
                & (clustered[:, 0] != clustered[:, 2]))
    clustered = clustered[distinct]
    _, first = np.unique(np.sort(clustered, axis=1), axis=0, return_index=True)
    clustered = clustered[np.sort(first)]                                   # keep the original order
    used = np.unique(clustered)
    new_index = np.full(len(counts), -1, dtype=np.int64)
    new_index[used] = np.arange(len(used))
    return centroids[used], new_index[clustered], new_index[cluster]


@dataclass(frozen=True, eq=False)
class VisualGeom:
    """One visual geom to draw: where it hangs and what it looks like.

    ``body`` the body it is fixed to; ``local_pose (4, 4)`` geom frame in the body frame;
    ``kind`` ``"mesh"``, ``"cylinder"`` or ``"box"``; ``vertices (V, 3)`` / ``faces (F, 3)`` for
    meshes (decimated, geom frame), ``size`` MuJoCo's geom size; ``rgba (4,)``.
    """

    name: str
    body: str
    local_pose: np.ndarray
    kind: str
    rgba: np.ndarray
    size: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def _pose(position: np.ndarray, quaternion_wxyz: np.ndarray) -> np.ndarray:
    import mujoco

    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, np.asarray(quaternion_wxyz, dtype=np.float64))
    pose = np.eye(4)
    pose[:3, :3] = rotation.reshape(3, 3)
    pose[:3, 3] = position
    return pose


@functools.lru_cache(maxsize=4)
def _visual_geoms_cached(arm: Ur5Arm, cell_size_m: float) -> tuple[VisualGeom, ...]:
    import mujoco

    model = arm.model
    geoms = []
    for geom in range(model.ngeom):
        if model.geom_group[geom] != 2:          # group 2: the MJCF's visual geoms (3: collision)
            continue
        geom_type = model.geom_type[geom]
        material = model.geom_matid[geom]
        rgba = model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]
        common = dict(name=model.geom(geom).name or f"geom{geom}",
                      body=model.body(model.geom_bodyid[geom]).name,
                      local_pose=_pose(model.geom_pos[geom], model.geom_quat[geom]),
                      rgba=np.array(rgba, dtype=np.float64), size=model.geom_size[geom].copy())
        if geom_type == mujoco.mjtGeom.mjGEOM_MESH:
            mesh = model.geom_dataid[geom]
            start, count = model.mesh_vertadr[mesh], model.mesh_vertnum[mesh]
            face_start, face_count = model.mesh_faceadr[mesh], model.mesh_facenum[mesh]
            vertices, faces, _ = decimate_mesh(model.mesh_vert[start:start + count],
                                               model.mesh_face[face_start:face_start + face_count],
                                               cell_size_m)
            geoms.append(VisualGeom(kind="mesh", vertices=vertices, faces=faces, **common))
        elif geom_type == mujoco.mjtGeom.mjGEOM_CYLINDER:
            geoms.append(VisualGeom(kind="cylinder", **common))
        elif geom_type == mujoco.mjtGeom.mjGEOM_BOX:
            geoms.append(VisualGeom(kind="box", **common))
        else:
            raise ValueError(f"geom {common['name']!r}: type {geom_type} has no Meshcat drawing here")
    return tuple(geoms)


def visual_geoms(arm: Ur5Arm, cell_size_m: float = 0.003) -> tuple[VisualGeom, ...]:
    """The arm's visual geoms (group 2: Menagerie meshes, the pen, the table), meshes decimated."""
    return _visual_geoms_cached(arm, float(cell_size_m))
