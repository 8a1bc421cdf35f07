"""Run provenance: the code that made a run (`provenance.json`), and the resume check against it.

``provenance.json`` in a run directory records ``jumpopt_version`` (from the installed package's
metadata, the one source of the version), ``git_commit``, ``git_dirty`` and ``git_diff_sha256``
(the SHA-256 of ``git diff HEAD``, so two dirty states differ) when the package lies in a git
repository, and the versions of ``python``, ``numpy``, ``numba`` and ``scipy``. "Other code" is
another jumpopt version, commit or dirty state (`CODE_KEYS`); a resume with other code is refused
unless allowed, and an allowed one is appended to ``code_changes`` (with the generation it resumed
at), so the file tells which code made which generations. The library versions are recorded only.
"""
from __future__ import annotations

import datetime
import hashlib
import importlib.metadata
import json
import logging
import platform
import subprocess
from pathlib import Path

from ..errors import RunDirError
from ..io import write_json_atomic

FILE = "provenance.json"
CODE_KEYS = ("jumpopt_version", "git_commit", "git_dirty", "git_diff_sha256")
LIBRARIES = ("numpy", "numba", "scipy")
_PACKAGE_DIR = Path(__file__).resolve().parents[1]
log = logging.getLogger(__name__)


def package_version(name: str = "jumpopt") -> str:
    """The installed version of a distribution ("unknown" when it is not installed)."""
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def _git(*args: str) -> str | None:
    """Output of a git command run in the package's folder, or None (no git, no repository)."""
    try:
        p = subprocess.run(["git", "-C", str(_PACKAGE_DIR), *args], capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    return p.stdout.decode(errors="replace") if p.returncode == 0 else None


def git_state() -> dict:
    """git_commit, git_dirty and git_diff_sha256 of the repository holding the package ({} if none)."""
    commit = _git("rev-parse", "HEAD")
    if commit is None:
        return {}
    status = _git("status", "--porcelain", "--untracked-files=no")
    diff = _git("diff", "HEAD") or ""
    return {"git_commit": commit.strip(), "git_dirty": bool(status and status.strip()),
            "git_diff_sha256": hashlib.sha256(diff.encode()).hexdigest() if diff else None}


def current() -> dict:
    """The provenance of the running code."""
    out = {"jumpopt_version": package_version()}
    out.update(git_state())
    out["python"] = platform.python_version()
    out.update({name: package_version(name) for name in LIBRARIES})
    return out


def code(prov: dict) -> dict:
    """The code fields of a provenance record (what must match for a resume)."""
    return {k: prov.get(k) for k in CODE_KEYS}


def read(run_dir) -> dict | None:
    """The provenance.json of a run directory, or None (runs made before provenance was recorded)."""
    try:
        return json.loads((Path(run_dir) / FILE).read_text())
    except FileNotFoundError:
        return None
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{Path(run_dir) / FILE}: not valid JSON ({exc})") from None


def latest_code(prov: dict) -> dict:
    """The code that made the run's latest generations (the last allowed change, else the creator)."""
    changes = prov.get("code_changes") or []
    return code(changes[-1] if changes else prov)


def _differences(old: dict, new: dict) -> str:
    """`key old -> new` for every code field that differs."""
    return ", ".join(f"{k} {old.get(k)} -> {new.get(k)}" for k in CODE_KEYS if old.get(k) != new.get(k))


def check_resume(run_dir, generation: int, allow: bool = False, now: dict | None = None) -> dict | None:
    """Refuse (RunDirError) to resume a run made by other code unless allow; log an allowed change.

    Returns the change appended to provenance.json (None when the code is the same).
    """
    now = current() if now is None else now
    prov = read(run_dir)
    if prov is None:
        diff = "no provenance.json: made by code that did not record it"
    else:
        diff = _differences(latest_code(prov), code(now))
    if not diff:
        return None
    if not allow:
        raise RunDirError(f"{run_dir}: the run was made by other code ({diff}); "
                          f"add --allow-code-change to resume it anyway")
    change = dict(now, resumed_at_generation=int(generation),
                  time=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"))
    prov = dict(prov or {}, code_changes=[*(prov or {}).get("code_changes", []), change])
    write_json_atomic(Path(run_dir) / FILE, prov)
    log.warning("jumpopt: resuming %s at generation %d with other code (%s); logged in %s",
                run_dir, generation, diff, FILE)
    return change
