"""Former home of the study's analysis, split into ``runs`` (reading a results file),
``images`` (full-grid field images), ``metrics`` (the measurements), ``lattice`` (the
lattice's ``E``, ``nu``, ``Gc``), ``summary`` (``summarize``, the definitions of the table)
and ``table`` (Markdown).  Only ``summarize`` is still importable from here, for the callers
not yet moved; import it from ``pdjax.analysis.summary``."""

from .summary import summarize  # noqa: F401
