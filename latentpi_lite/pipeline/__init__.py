"""The pipeline: profiles and output folders, provenance, the cached sweep runner, ``reproduce``, the report."""
