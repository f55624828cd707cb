"""The package's version: the one place it is written (pyproject.toml reads
it from here; the modules that key caches or reports by it import it
from here, not from the package's top)."""

__version__ = '0.2.0'
