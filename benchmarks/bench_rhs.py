"""CPU time of one Hill rhs call (configs/hill.toml, state at t = 0), in a compiled loop of 2e5 calls, best of 7.

    python benchmarks/bench_rhs.py
"""
import time
from pathlib import Path

import numpy as np
from numba import njit

from jumpopt.config import load_config
from jumpopt.simulate import Simulator, ce_hill
from jumpopt.simulate.body import N_WS
from jumpopt.simulate.layout import NW

ROOT = Path(__file__).resolve().parents[1]


@njit
def loop(rhs, n, y, z, stim, sp, mp, cp, ip, dy, w, ws):
    """n rhs calls at a slowly moving state."""
    for _ in range(n):
        y[0] += 1e-12
        rhs(0.0, y, z, stim, sp, mp, cp, ip, dy, w, ws)


def main() -> None:
    s = Simulator(load_config(ROOT / "configs" / "hill.toml"))
    y = s.y0.copy()
    args = (y, s.setup.z, s.init.stim0.copy(), s.arrays.sp, s.mp, s.setup.cp, s.arrays.ip, np.zeros_like(y), np.zeros(NW),
            np.zeros(N_WS))
    loop(ce_hill.rhs, 10, *args)
    best = np.inf
    for _ in range(7):
        t = time.process_time()
        loop(ce_hill.rhs, 200_000, *args)
        best = min(best, (time.process_time() - t) / 200_000)
    print(f"hill rhs: {best * 1e9:.0f} ns per call (CPU, best of 7)")


if __name__ == "__main__":
    main()
