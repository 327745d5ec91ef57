"""The teaching notebooks' stages and text: ``notebook01``-``notebook03`` (their figures), ``text``
(the Markdown notebooks 04 and 07 show)."""
