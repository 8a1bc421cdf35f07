"""Reading a run directory back: `load_run(path)` -> evaluations and generations as DataFrames."""
from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from ..errors import RunDirError


@dataclass
class Run:
    """A run directory's contents; ``evaluations, generations = load_run(path)`` unpacks the two frames.

    evaluations : one row per individual and generation (columns `EVALUATION_COLUMNS` + `TIMING_COLUMNS`).
    generations : one row per generation (`GENERATION_COLUMNS` + `GENERATION_TIMING_COLUMNS`).
    best : best.json; checkpoint : checkpoint.json (None before the first generation);
    config : the resolved config as a dict; trajectory : the best jump (None until the run ends).
    provenance : provenance.json, the code that made the run (None for runs made before it was recorded).
    Only committed generations (those the checkpoint covers) are read.
    """

    path: Path
    evaluations: pd.DataFrame
    generations: pd.DataFrame
    best: dict | None
    checkpoint: dict | None
    config: dict
    trajectory: pd.DataFrame | None = field(default=None, repr=False)
    provenance: dict | None = None

    def __iter__(self):
        yield self.evaluations
        yield self.generations

    @property
    def finished(self) -> bool:
        """True when the run stopped by one of its rules (not by a kill or Ctrl-C)."""
        return bool(self.checkpoint and self.checkpoint.get("stop_reason"))

    def load_config(self):
        """The run's config as a `Config` (a parameter-set path is resolved against the run directory)."""
        from ..config import loads_resolved
        return loads_resolved((self.path / "config.toml").read_text(), base_dir=self.path)


def load_run(path) -> Run:
    """Read the run directory at path (see `jumpopt.runner.rundir` for the layout)."""
    from ..io import read_parquet
    from ..runner import provenance
    from ..runner.rundir import RunDir
    rd = RunDir(path)
    if not rd.hash_file.is_file():
        raise RunDirError(f"{rd.path}: not a jumpopt run directory (no config_hash)")
    checkpoint = rd.read_checkpoint()
    n = 0 if checkpoint is None else int(checkpoint["generations"])
    trajectory = read_parquet(rd.trajectory_file) if rd.trajectory_file.is_file() else None
    return Run(path=rd.path, evaluations=rd.read_evaluations(n), generations=rd.read_generations(n),
               best=rd.read_best(), checkpoint=checkpoint, config=tomllib.loads(rd.config_file.read_text()),
               trajectory=trajectory, provenance=provenance.read(rd.path))
