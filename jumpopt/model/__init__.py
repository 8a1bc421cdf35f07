"""The model's physics as small compiled functions; importing it installs the package-wide cache stamp (numba_cache)."""
from . import numba_cache  # noqa: F401  (before any cached function of jumpopt is defined)
