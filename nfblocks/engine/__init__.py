"""The engine: one graph of a loop's blocks, the backends that evaluate it
(scheduled Python, compiled numba, python-control's own) and ``simulate``."""

from . import _pickle  # noqa: F401  (registers the interconnect pickler)
