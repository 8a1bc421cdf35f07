"""Numba options shared by the hot functions (docs/model.md §8).

NO_REFCOUNT compiles a function without the Numba runtime's reference counting. Every array argument of a
compiled function, and every array bound inside a helper inlined at Numba-IR level, otherwise costs an atomic
increment and decrement per call: about 55 pairs per Hill rhs call, a quarter of a jump's time. A function
compiled so may not allocate (no np.empty, no copies, no slice assignment); the callers own every buffer.
"""
NO_REFCOUNT = {"_nrt": False}
