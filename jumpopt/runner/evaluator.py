"""The evaluator: six switch times -> one simulation -> fitness (the jump height) and diagnostics.

It knows nothing of bits or generations. An `Evaluator` is a small picklable callable (it carries
only the config); the `Simulator` it runs is built once per process and kept in a per-process
cache keyed by the config hash, so a worker builds it on its first task (or in its initializer,
via `warm`) and reuses it for every later one.
"""
from __future__ import annotations

import os
import socket
import time

from ..config import Config, config_hash

# What an evaluation returns: the deterministic fields (logged and compared across executors) ...
RESULT_FIELDS = ("fitness", "height", "takeoff_time", "pushoff_from_switch", "pushoff_from_motion", "status")
# ... and the timing fields (seconds inside the worker around the simulation, the worker's id).
TIMING_FIELDS = ("seconds", "worker")

_SIMULATORS: dict = {}          # per process: config hash -> Simulator
_HOST = socket.gethostname()


def worker_id() -> str:
    """This process as host:pid."""
    return f"{_HOST}:{os.getpid()}"


class Evaluator:
    """Picklable callable: six switch times (s, sol .. ham) -> dict of RESULT_FIELDS and TIMING_FIELDS.

    fitness = height, the simulator's peak COM height (m); for a failed jump that is the docs/model.md §9 value
    (COM height at the stop), never NaN. status is the `Status` name ('ok', 't_max', ...).
    """

    def __init__(self, config: Config):
        self.config = config
        self.key = config_hash(config)

    def simulator(self):
        """This process's Simulator of the config (built on first use)."""
        sim = _SIMULATORS.get(self.key)
        if sim is None:
            from ..simulate import Simulator
            sim = _SIMULATORS[self.key] = Simulator(self.config)
        return sim

    def warm(self) -> None:
        """Build the Simulator and run the config's pattern once (compiles, or loads the Numba cache).

        On a cold cache the integrator kernel compiles in a second process while this one compiles the CE
        (simulate.precompile.kernel_beside; docs/model.md §8.1).
        """
        if self.key not in _SIMULATORS:
            from ..simulate.precompile import kernel_beside
            with kernel_beside(self.config):
                self.simulator()
        self.simulator().run(None, record=False)

    def __call__(self, switch_times) -> dict:
        sim = self.simulator()
        t0 = time.perf_counter()
        r = sim.run(switch_times, record=False)
        seconds = time.perf_counter() - t0
        return {"fitness": float(r.height), "height": float(r.height), "takeoff_time": float(r.takeoff_time),
                "pushoff_from_switch": float(r.pushoff_from_switch),
                "pushoff_from_motion": float(r.pushoff_from_motion),
                "status": str(r.status), "seconds": seconds, "worker": worker_id()}

    def __repr__(self) -> str:
        return f"Evaluator({self.config.name!r}, muscle={self.config.model.muscle!r}, hash={self.key})"
