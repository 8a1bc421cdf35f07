"""Atomic file writes (temporary file in the same folder, fsync, then rename) and parquet I/O."""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import JumpoptError

# pandas is imported where it is used: the command line imports this module before it parses (check_writable)
if TYPE_CHECKING:
    import pandas as pd

_UMASK = os.umask(0)
os.umask(_UMASK)


def check_writable(path, folder: bool = False) -> Path:
    """The path if a file (folder=True: a folder) can be written there, else a JumpoptError naming it and why.

    Checked before long work, so that a bad output path fails at once: the path is not a folder (a file) or a file
    (a folder), and its nearest existing folder is one this process may write in (the rest is created).
    """
    path = Path(path)
    want, other = ("folder", "file") if folder else ("file", "folder")
    if path.exists() and path.is_dir() != folder:
        raise JumpoptError(f"{path}: expected a {want}, found a {other}")
    start = path if folder else path.parent
    for p in (start, *start.parents):
        if p.exists():
            if not p.is_dir():
                raise JumpoptError(f"{path}: cannot write here, {p} is a file")
            if not os.access(p, os.W_OK | os.X_OK):
                raise JumpoptError(f"{path}: cannot write here, {p} is not writable")
            break
    return path


def _atomic_write(path: Path, write) -> Path:
    """Call write(fileobj) on a temporary file beside path, then rename it onto path (errors name the path)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise JumpoptError(f"{path}: cannot write ({exc.strerror or exc})") from exc
    try:
        with os.fdopen(fd, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)        # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(exc, OSError):       # a full disk, a folder at the path, ...: the user's, in one line
            raise JumpoptError(f"{path}: cannot write ({exc.strerror or exc})") from exc
        raise
    return path


# figure formats by file suffix (matplotlib's Agg, PDF, SVG and PS backends); a path without a suffix is PNG
FIGURE_FORMATS = ("png", "pdf", "svg", "eps", "ps", "jpg", "jpeg", "tif", "tiff", "webp")


def figure_format(path) -> str:
    """The figure format of a path's suffix (none: png); a JumpoptError for another suffix."""
    fmt = Path(path).suffix[1:].lower() or "png"
    if fmt not in FIGURE_FORMATS:
        raise JumpoptError(f"{path}: unknown figure format {fmt!r} (expected one of {', '.join(FIGURE_FORMATS)})")
    return fmt


def write_figure_atomic(path, fig, dpi: int) -> Path:
    """Save a matplotlib figure atomically, in the format of the path's suffix (figure_format)."""
    fmt = figure_format(path)
    return _atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=dpi))


def write_bytes_atomic(path, data: bytes) -> Path:
    """Write bytes atomically."""
    return _atomic_write(path, lambda fh: fh.write(data))


def write_text_atomic(path, text: str) -> Path:
    """Write text (UTF-8) atomically."""
    return write_bytes_atomic(path, text.encode())


def write_json_atomic(path, obj) -> Path:
    """Write an object as indented JSON atomically."""
    return write_text_atomic(path, json.dumps(obj, indent=2, sort_keys=True) + "\n")


def write_parquet_atomic(path, frame: pd.DataFrame) -> Path:
    """Write a DataFrame as parquet (pyarrow) atomically."""
    return _atomic_write(path, lambda fh: frame.to_parquet(fh, engine="pyarrow", index=False))


def write_columns_atomic(path, columns: dict) -> Path:
    """Write named columns (arrays or lists, in order) as parquet atomically, without building a DataFrame.

    A quarter of `write_parquet_atomic`'s time for a generation's 100 rows; reads back as the same DataFrame.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    table = pa.table(columns)
    return _atomic_write(path, lambda fh: pq.write_table(table, fh))


def read_parquet(path) -> pd.DataFrame:
    """Read a parquet file."""
    import pandas as pd
    return pd.read_parquet(path, engine="pyarrow")
