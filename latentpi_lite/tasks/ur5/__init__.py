"""A UR5e writes the letters: robot model, FK/IK, the paper's waypoint loop, Meshcat pages.

==================== ===========================================================================
module               holds
==================== ===========================================================================
:mod:`.kinematics`   the Menagerie UR5e with a pen and a table: :class:`Ur5Arm` (FK, Jacobians,
                     IK), :func:`load_ur5`
:mod:`.writing`      :class:`LetterWorkspace` (letter units <-> table metres), :func:`write_letter`
                     (the waypoint loop), :class:`WritingRun`, :class:`ReplayPolicy`
:mod:`.meshes`       :func:`decimate_mesh`, the arm's :func:`visual_geoms`
:mod:`.scene`        Meshcat's server lifetime, :class:`WritingScene` (drawing and animation)
:mod:`.pages`        :func:`export_page`, :func:`write_page` (page + top-down PNG still),
                     :func:`top_down_camera`, :func:`plot_trails`
:mod:`.browser`      headless Chromium: :func:`find_chromium`, :func:`render_page_png`, ...
==================== ===========================================================================

Every public name is re-exported here: ``from latentpi_lite.tasks import ur5`` then
``ur5.write_letter(...)``. Metres and radians throughout; letter coordinates in the letter data's
units. Setting ``ur5.CHROMIUM_CANDIDATES`` here changes what :func:`find_chromium` tries.
"""

from latentpi_lite.tasks.ur5.kinematics import (
    DOWN,
    JOINT_NAMES,
    PEN_BODY,
    PEN_RGBA,
    PEN_TIP_SITE,
    TABLE_GEOM,
    TABLE_RGBA,
    IKResult,
    UnreachableTargetError,
    Ur5Arm,
    build_ur5_spec,
    load_ur5,
    ur5e_mjcf_path,
)
from latentpi_lite.tasks.ur5.writing import (
    LetterWorkspace,
    ReplayPolicy,
    WritingRun,
    reference_letter,
    write_letter,
)
from latentpi_lite.tasks.ur5.meshes import VisualGeom, decimate_mesh, visual_geoms
from latentpi_lite.tasks.ur5.scene import (
    TRAIL_CLEARANCE_M,
    ArmDrawing,
    WritingScene,
    meshcat_visualizer,
    start_visualizer,
    stop_visualizer,
    visualizer_running,
)
from latentpi_lite.tasks.ur5.browser import (
    CHROMIUM_CANDIDATES,
    CHROMIUM_INSTALL_HINT,
    MissingBrowserWarning,
    chromium_available,
    chromium_version,
    find_chromium,
    read_png,
    render_page_png,
)
from latentpi_lite.tasks.ur5.pages import (
    STILL_FILL,
    default_camera,
    export_page,
    plot_trails,
    top_down_camera,
    write_page,
)

__all__ = [
    "CHROMIUM_CANDIDATES", "CHROMIUM_INSTALL_HINT", "DOWN", "JOINT_NAMES", "PEN_BODY", "PEN_RGBA",
    "PEN_TIP_SITE", "TABLE_GEOM", "TABLE_RGBA", "TRAIL_CLEARANCE_M",
    "ArmDrawing", "IKResult", "LetterWorkspace", "MissingBrowserWarning", "ReplayPolicy",
    "UnreachableTargetError", "Ur5Arm", "VisualGeom", "WritingRun", "WritingScene",
    "STILL_FILL", "build_ur5_spec", "chromium_available", "chromium_version", "decimate_mesh",
    "default_camera", "export_page", "find_chromium", "load_ur5", "meshcat_visualizer", "plot_trails",
    "read_png", "reference_letter", "render_page_png", "start_visualizer", "stop_visualizer",
    "top_down_camera", "ur5e_mjcf_path", "visual_geoms", "visualizer_running", "write_letter", "write_page",
]
