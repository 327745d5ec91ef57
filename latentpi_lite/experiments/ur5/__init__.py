"""The UR5e writing the letters: ``pages`` (the ``ur5`` stage and notebook 06's pages)."""
