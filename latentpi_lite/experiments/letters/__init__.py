"""Letter writing (Fig. 2): ``job`` (settings, one trained letter model and its curves), ``training``
(the selection rule), ``stats`` (aggregation), ``legibility`` (the letters read back), ``figures``
(the figures, tables and the ``fig2`` stage)."""
