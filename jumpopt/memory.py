"""Memory a config implies, estimated from its size-deciding fields before anything is allocated.

`check(config)` raises `ConfigError` with one line naming the field(s) of the largest part, the
estimate and the limit `run.memory_limit_gb` (None: half of the machine's memory) when the estimate
is above the limit. Numba-free and allocation-free: it only counts. The parts (docs/model.md §8):

- the Huxley reference grid: `huxley.dx` sets the bins per muscle, (3 + 2 eps + sf (lcerel_max -
  lcerel_min)) / dx + 2 (the span of `model.huxley.bin_grid`), held in about `STATE_COPIES` state
  vectors of the integrators and the setup;
- n(x) snapshots: `huxley.snapshot_every` and `integrator.dt` (Heun) set the rows, each a copy of the
  snapshot muscle's bins, plus the long table made from them;
- the huxley-fast window: `huxley.fast_window` bins per muscle in the between-step state;
- the trajectory: `integrator.record_dt` against t_max = max(switch time) + t_after_last_switch
  (`optimizer.t_hi` bounds the switch times of an optimisation) sets the rows of `REC_COLUMNS` values;
- the optimisation: `ga.population` individuals per generation (records, log rows, `ga.bits` bits
  each) and the memo of every distinct genome simulated (`optimizer.max_evaluations`, or
  `ga.max_generations` x `ga.population`).
The simulation parts count once per worker process (`processes`).
"""
from __future__ import annotations

import os

from .errors import ConfigError

GIB = 2.0 ** 30
STATE_COPIES = 10           # y0, y, stages and temporaries of the integrators and the CE setup (float64)
REC_COLUMNS = 91            # jumpopt.simulate.integrators.REC_COLS (1 + 20 shared states + 70 outputs)
TRAJECTORY_COPIES = 3       # the record array, the DataFrame, the parquet buffer
SNAPSHOT_COPIES = 4         # the raw rows and the long (t, x, n) table
RECORD_BYTES = 1000         # one evaluation: its result dict, log row and diagnostics
MEMO_BYTES = 800            # one memo entry (genome key, fitness, diagnostics)
FAST_NH = 19                # header values per muscle of the huxley-fast state (ce_huxley_fast.NH)


def machine_memory() -> float:
    """Physical memory of this machine (bytes)."""
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def limit_bytes(config) -> float:
    """run.memory_limit_gb in bytes (None: half of the machine's memory)."""
    gb = config.run.memory_limit_gb
    return machine_memory() / 2 if gb is None else gb * GIB


def huxley_bins(config) -> int:
    """Bins per muscle of the reference Huxley grid (the span of model.huxley.bin_grid, its worst case)."""
    hc, ic = config.huxley, config.integrator
    span = 3.0 + 2.0 * hc.eps + hc.sf * (ic.lcerel_max - ic.lcerel_min)
    return int(span / hc.dx) + 2


def t_max(config) -> float:
    """Longest simulated time (s): the latest switch time (config or GA bound) + t_after_last_switch."""
    latest = max(max(config.stimulation.switch_times), max(config.optimizer.bounds()[1]), 0.0)
    return latest + config.integrator.t_after_last_switch


def parts(config, processes: int = 1) -> list[tuple[str, str, float]]:
    """(fields, what, bytes) of each part of the estimate."""
    ic, hc, g, o = config.integrator, config.huxley, config.ga, config.optimizer
    out = []
    muscle = config.model.muscle
    steps = t_max(config) / (ic.dt if ic.method == "heun" else 1e-4)
    if muscle == "huxley":
        bins = huxley_bins(config)
        out.append(("huxley.dx", f"{bins:,} bins per muscle", processes * 8.0 * STATE_COPIES * 6 * (bins + 2)))
        if hc.snapshot_every > 0:
            rows = steps / hc.snapshot_every + 2
            out.append(("huxley.snapshot_every", f"{rows:,.0f} n(x) snapshots of {bins:,} bins",
                        processes * 8.0 * SNAPSHOT_COPIES * rows * (bins + 2)))
    if muscle == "huxley-fast":
        out.append(("huxley.fast_window", f"{hc.fast_window:,} window bins per muscle",
                    processes * 8.0 * STATE_COPIES * 6 * (FAST_NH + hc.fast_window)))
    if ic.record_dt > 0:
        rows = t_max(config) / max(ic.record_dt, ic.dt if ic.method == "heun" else 0.0) + 3
        out.append(("integrator.record_dt", f"{rows:,.0f} trajectory rows",
                    processes * 8.0 * TRAJECTORY_COPIES * rows * REC_COLUMNS))
    out.append(("ga.population", f"{g.population:,} individuals per generation",
                g.population * (RECORD_BYTES + 4.0 * 6 * g.bits)))
    evaluations = [n for n in (o.max_evaluations, g.max_generations * g.population) if n > 0]
    if evaluations:
        out.append(("optimizer.max_evaluations/ga.max_generations", f"a memo of up to {min(evaluations):,} genomes",
                    MEMO_BYTES * float(min(evaluations))))
    return out


def estimate(config, processes: int = 1) -> float:
    """Total estimated bytes."""
    return sum(b for _, _, b in parts(config, processes))


def require(parts_: list[tuple[str, str, float]], limit_gb: float | None) -> None:
    """Raise ConfigError (one line: field, estimate, limit) when the parts add up to more than limit_gb."""
    limit = machine_memory() / 2 if limit_gb is None else limit_gb * GIB
    total = sum(b for _, _, b in parts_)
    if total <= limit:
        return
    fields, what, largest = max(parts_, key=lambda p: p[2])
    source = "half of this machine's memory" if limit_gb is None else "memory_limit_gb"
    raise ConfigError(f"{fields}: needs about {total / GIB:.3g} GiB ({what}: {largest / GIB:.3g} GiB), "
                      f"above the memory limit of {limit / GIB:.3g} GiB ({source}; set memory_limit_gb to change it)")


def fibre_parts(fields_bins: tuple[str, int] | None, fields_rows: tuple[str, int], columns: int) -> list:
    """Parts of a fibre protocol run: the full model's bins (in STATE_COPIES vectors) and the record rows."""
    out = []
    if fields_bins is not None:
        out.append((fields_bins[0], f"{fields_bins[1]:,} bins", 8.0 * STATE_COPIES * fields_bins[1]))
    out.append((fields_rows[0], f"{fields_rows[1]:,} trajectory rows",
                8.0 * TRAJECTORY_COPIES * fields_rows[1] * columns))
    return out


def check(config, processes: int = 1) -> None:
    """Raise ConfigError (one line: field, estimate, limit) when the config needs more than run.memory_limit_gb."""
    limit = limit_bytes(config)
    ps = parts(config, processes)
    total = sum(b for _, _, b in ps)
    if total <= limit:
        return
    fields, what, largest = max(ps, key=lambda p: p[2])
    where = f" on {processes} worker processes" if processes > 1 else ""
    source = "half of this machine's memory" if config.run.memory_limit_gb is None else "run.memory_limit_gb"
    raise ConfigError(f"{fields}: needs about {total / GIB:.3g} GiB{where} ({what}: {largest / GIB:.3g} GiB), "
                      f"above the memory limit of {limit / GIB:.3g} GiB ({source}; "
                      "set run.memory_limit_gb to change it)")
