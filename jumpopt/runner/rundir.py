"""The run directory: layout, the config copy and its hash, and every file a run writes (atomically).

Layout of ``<runs_dir>/<name>/``::

    config.toml                 the resolved config (every default written out, [run] included)
    config_hash                 16 hex digits: the hash of the config without [run] (config.science_dict)
    evaluations/gen_00000.parquet   one row per individual of generation 0, in population order ...
    generations.parquet         one row per generation (summary)
    checkpoint.json             GA state + bit-generator state + controller state (the commit point)
    best.json                   the best individual so far (at the end: with the stop reason)
    best_trajectory.parquet     at the end: the best jump's recorded trajectory
    provenance.json             the code that made the run (`jumpopt.runner.provenance`)

Every file is written to a temporary file beside it and renamed (`jumpopt.io`), so a kill at any
moment leaves each file either as it was or complete. Every generation writes its evaluations file; a
commit then writes the summary, the checkpoint (the commit point) and best.json of the last finished
generation, at most every ``run.checkpoint_seconds`` (default 1 s; 0: every generation), and always at
the end, after Ctrl-C and after an error. A `BackgroundWriter` does these writes in that order in one
thread while the next generation is evaluated. A resume continues from the checkpoint; files of later
generations (written before a kill but not committed) are ignored and rewritten identically, so a kill
costs at most the last ``run.checkpoint_seconds`` of simulations.

The checkpoint holds the controller state without its memo: the memo (genome -> fitness) is exactly
the rows with ``cache_hit == False`` of the committed evaluation files, and is rebuilt from them on
resume (a 1e5-entry memo in JSON after every generation would cost about 0.1 s per generation).
The checkpoint records the memo's size, which the rebuilt memo must match.

Deterministic columns are a pure function of the config (same on any executor, after any resume);
the timing columns (`TIMING_COLUMNS`, `GENERATION_TIMING_COLUMNS`) are not and must be ignored
when runs are compared.
"""
from __future__ import annotations

import json
import os
import queue
import threading
from pathlib import Path

import pandas as pd

from ..config import MUSCLES, Config, config_hash, resolved_toml
from ..errors import JumpoptError, RunDirError
from ..io import (
    check_writable,
    read_parquet,
    write_columns_atomic,
    write_json_atomic,
    write_parquet_atomic,
    write_text_atomic,
)

CHECKPOINT_VERSION = 1
SWITCH_COLUMNS = tuple(f"t_{m}" for m in MUSCLES)
EVALUATION_COLUMNS = ("generation", "index", "genome", *SWITCH_COLUMNS, "fitness", "height", "takeoff_time",
                      "pushoff_from_switch", "pushoff_from_motion", "status", "cache_hit")
TIMING_COLUMNS = ("seconds", "worker")       # seconds: simulation wall time (NaN for cache hits); worker: host:pid
GENERATION_COLUMNS = ("generation", "best", "best_genome", "generation_best", "mean", "std", "simulations",
                      "simulations_total", "cache_hits", "failures")
GENERATION_TIMING_COLUMNS = ("wall_seconds",)


def run_path(config: Config) -> Path:
    """Where the config's run lives: run.runs_dir / (run.name or the config's name)."""
    return Path(config.run.runs_dir) / (config.run.name or config.name)


class RunDir:
    """One run directory; `open` checks it against a config without writing anything."""

    def __init__(self, path):
        self.path = Path(path)

    # -- paths -------------------------------------------------------------------------------
    @property
    def config_file(self) -> Path:
        return self.path / "config.toml"

    @property
    def hash_file(self) -> Path:
        return self.path / "config_hash"

    @property
    def evaluations_dir(self) -> Path:
        return self.path / "evaluations"

    def generation_file(self, generation: int) -> Path:
        return self.evaluations_dir / f"gen_{generation:05d}.parquet"

    @property
    def generations_file(self) -> Path:
        return self.path / "generations.parquet"

    @property
    def checkpoint_file(self) -> Path:
        return self.path / "checkpoint.json"

    @property
    def best_file(self) -> Path:
        return self.path / "best.json"

    @property
    def trajectory_file(self) -> Path:
        return self.path / "best_trajectory.parquet"

    # -- opening -----------------------------------------------------------------------------
    def stored_hash(self) -> str | None:
        """The config hash stored in the directory, or None."""
        try:
            return self.hash_file.read_text().strip()
        except FileNotFoundError:
            return None

    @classmethod
    def open(cls, config: Config, resume: bool = False, path=None) -> RunDir:
        """The run directory of config, checked (read only): new, or holding this config's run when resuming."""
        rd = cls(run_path(config) if path is None else path)
        want = config_hash(config)
        p = rd.path
        if p.exists() and not p.is_dir():
            raise RunDirError(f"{p}: exists and is not a directory")
        if not p.exists():
            try:
                check_writable(p, folder=True)      # a file on the path, or a folder this process may not write in
            except JumpoptError as exc:
                raise RunDirError(f"run.runs_dir / run.name: {exc}") from None
        stored = rd.stored_hash() if p.is_dir() else None
        if stored is not None and stored != want:
            raise RunDirError(f"{p}: holds a run of another config (config_hash {stored}, this config {want}); "
                              f"choose another --name or --runs-dir")
        if stored is None and p.is_dir() and any(p.iterdir()):
            raise RunDirError(f"{p}: exists and is not a jumpopt run directory (no config_hash); "
                              f"choose another --name or --runs-dir")
        if resume and stored is None:
            raise RunDirError(f"{p}: no run to resume")
        if not resume and stored is not None:
            ck = rd.read_checkpoint()
            where = "not started" if ck is None else (
                f"{'finished' if ck.get('stop_reason') else 'stopped'} after generation {ck['generations'] - 1}")
            raise RunDirError(f"{p}: a run of this config exists ({where}); add --resume to continue it, "
                              f"or choose another --name")
        return rd

    @property
    def provenance_file(self) -> Path:
        return self.path / "provenance.json"

    def create(self, config: Config, provenance: dict | None = None) -> None:
        """Write config.toml, provenance.json and config_hash (config_hash last: it marks a complete start)."""
        self.evaluations_dir.mkdir(parents=True, exist_ok=True)
        write_text_atomic(self.config_file, resolved_toml(config))
        if provenance is not None:
            write_json_atomic(self.provenance_file, provenance)
        write_text_atomic(self.hash_file, config_hash(config) + "\n")

    def temporary_files(self) -> list[Path]:
        """Temporary files of atomic writes that a kill cut short (``.<name>.*.tmp``)."""
        return sorted(f for d in (self.path, self.evaluations_dir) if d.is_dir()
                      for f in d.glob(".*.tmp") if f.is_file())

    def remove_temporary(self) -> None:
        """Delete the temporary files of writes cut short by a kill."""
        for f in self.temporary_files():
            f.unlink(missing_ok=True)

    # -- per generation ----------------------------------------------------------------------
    def write_generation(self, generation: int, columns: dict) -> None:
        """evaluations/gen_NNNNN.parquet from its columns (EVALUATION_COLUMNS + TIMING_COLUMNS, in order)."""
        names = EVALUATION_COLUMNS + TIMING_COLUMNS
        write_columns_atomic(self.generation_file(generation), {c: columns[c] for c in names})

    def write_generations(self, rows: list) -> None:
        """generations.parquet (the whole summary so far) from its rows (dicts of GENERATION_COLUMNS + timing)."""
        names = GENERATION_COLUMNS + GENERATION_TIMING_COLUMNS
        write_columns_atomic(self.generations_file, {c: [r[c] for r in rows] for c in names})

    def write_checkpoint(self, data: dict) -> None:
        """checkpoint.json (compact JSON; the commit point of a generation)."""
        write_text_atomic(self.checkpoint_file, json.dumps(data, separators=(",", ":")) + "\n")

    def write_best(self, data: dict) -> None:
        """best.json."""
        write_json_atomic(self.best_file, data)

    def write_trajectory(self, frame: pd.DataFrame) -> None:
        """best_trajectory.parquet."""
        write_parquet_atomic(self.trajectory_file, frame)

    # -- reading -----------------------------------------------------------------------------
    def read_checkpoint(self) -> dict | None:
        """The checkpoint, or None before the first generation."""
        try:
            text = self.checkpoint_file.read_text()
        except FileNotFoundError:
            return None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise RunDirError(f"{self.checkpoint_file}: not valid JSON ({exc})") from None
        if data.get("version") != CHECKPOINT_VERSION:
            raise RunDirError(f"{self.checkpoint_file}: unsupported checkpoint version {data.get('version')!r}")
        return data

    def committed_generations(self) -> int:
        """Generations covered by the checkpoint (0 without one)."""
        ck = self.read_checkpoint()
        return 0 if ck is None else int(ck["generations"])

    def read_evaluations(self, generations: int | None = None) -> pd.DataFrame:
        """The evaluation rows of generations 0 .. generations-1 (default: the committed ones)."""
        n = self.committed_generations() if generations is None else generations
        frames = []
        for g in range(n):
            f = self.generation_file(g)
            if not f.is_file():
                raise RunDirError(f"{f}: missing (the checkpoint covers {n} generations)")
            frames.append(read_parquet(f))
        if not frames:
            return pd.DataFrame({c: pd.Series(dtype=object) for c in EVALUATION_COLUMNS + TIMING_COLUMNS})
        return pd.concat(frames, ignore_index=True)

    def read_generations(self, generations: int | None = None) -> pd.DataFrame:
        """The summary rows of generations 0 .. generations-1 (default: the committed ones)."""
        n = self.committed_generations() if generations is None else generations
        if not self.generations_file.is_file():
            if n:
                raise RunDirError(f"{self.generations_file}: missing (the checkpoint covers {n} generations)")
            return pd.DataFrame({c: pd.Series(dtype=object) for c in GENERATION_COLUMNS + GENERATION_TIMING_COLUMNS})
        frame = read_parquet(self.generations_file)
        frame = frame[frame["generation"] < n].reset_index(drop=True)
        if len(frame) != n:
            raise RunDirError(f"{self.generations_file}: has {len(frame)} of the {n} committed generations")
        return frame

    def read_best(self) -> dict | None:
        """best.json, or None."""
        try:
            return json.loads(self.best_file.read_text())
        except FileNotFoundError:
            return None

    def __repr__(self) -> str:
        return f"RunDir({os.fspath(self.path)!r})"


class BackgroundWriter:
    """Calls write functions in one background thread, in submission order; errors resurface in the caller."""

    def __init__(self, max_pending: int = 16):
        self._queue: queue.Queue = queue.Queue(maxsize=max_pending)
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._loop, name="jumpopt-writer", daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while True:
            job = self._queue.get()
            try:
                if job is None:
                    return
                if self._error is None:
                    fn, args = job
                    fn(*args)
            except BaseException as exc:  # kept for the caller; later writes are skipped
                self._error = exc
            finally:
                self._queue.task_done()

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def submit(self, fn, *args) -> None:
        """Queue fn(*args) after everything queued before."""
        self._raise()
        self._queue.put((fn, args))

    def flush(self) -> None:
        """Wait until everything queued is written; raise the first write error."""
        self._queue.join()
        self._raise()

    def close(self) -> None:
        """Flush and stop the thread."""
        try:
            self.flush()
        finally:
            self._queue.put(None)
            self._thread.join()
