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

Import the submodule, e.g. ``from latentpi_lite.tasks.ur5 import writing``; this package file
imports nothing. Metres and radians throughout; letter coordinates in the letter data's units.
"""
