"""The model's physics as small compiled functions (each module with cached kernels imports numba_cache first)."""
