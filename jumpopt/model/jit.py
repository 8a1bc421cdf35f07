"""Numba options shared by the hot functions (docs/model.md §8).

NO_REFCOUNT compiles a function without the Numba runtime's reference counting. Every array argument of a
compiled function, and every array bound inside a helper inlined at Numba-IR level, otherwise costs an atomic
increment and decrement per call: about 55 pairs per Hill rhs call, a quarter of a jump's time. A function
compiled so may not allocate (no np.empty, no copies, no slice assignment); the callers own every buffer.
"""
NO_REFCOUNT = {"_nrt": False}

# A jitted helper that no Python code calls (only other jitted functions): compiled without its CPython and C
# wrappers, ~40-70 ms less cold compile per helper (docs/model.md §8.1). Calling one from Python is not possible (its
# dispatcher has no entry point); a helper that a test or a Python caller needs keeps its wrappers.
INTERNAL = {"no_cpython_wrapper": True, "no_cfunc_wrapper": True}
