"""The six muscles, in the order of every per-muscle array, column suffix and switch-time vector."""

MUSCLES = ("sol", "gas", "vas", "rec", "glu", "ham")
N_MUSCLES = len(MUSCLES)
