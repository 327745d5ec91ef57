"""The experiments: one module per table or figure set of the paper (and per teaching notebook)."""
