"""Atomic writes: the output path checked before work, OS errors as one line naming the path, figure formats."""
import os
from pathlib import Path

import pytest

from jumpopt.errors import JumpoptError
from jumpopt.io import check_writable, figure_format, write_figure_atomic, write_text_atomic


def test_check_writable(tmp_path):
    """A new nested file or folder is fine; a file on the path, a folder for a file and a file for a folder are not."""
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert check_writable(tmp_path / "new" / "deeper" / "out.parquet") == tmp_path / "new" / "deeper" / "out.parquet"
    assert check_writable(tmp_path / "new" / "folder", folder=True) == tmp_path / "new" / "folder"
    assert not (tmp_path / "new").exists()                          # checked, not created
    with pytest.raises(JumpoptError, match=f"cannot write here, {afile} is a file"):
        check_writable(afile / "sub" / "out.parquet")
    with pytest.raises(JumpoptError, match="expected a file, found a folder"):
        check_writable(tmp_path)
    with pytest.raises(JumpoptError, match="expected a folder, found a file"):
        check_writable(afile, folder=True)
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    if os.geteuid() != 0:                                           # root writes anywhere
        with pytest.raises(JumpoptError, match=f"cannot write here, {locked} is not writable"):
            check_writable(locked / "out.csv")


def test_check_writable_asks_the_nearest_existing_folder(tmp_path, monkeypatch):
    """The write permission asked for is that of the nearest existing folder, for a new file and a new folder
    (os.access patched to refuse that one folder, so the branch runs as root too, as on CI)."""
    import jumpopt.io as jio
    asked = []
    monkeypatch.setattr(jio.os, "access", lambda p, mode: asked.append(Path(p)) or Path(p) != tmp_path)
    with pytest.raises(JumpoptError, match=f"cannot write here, {tmp_path} is not writable"):
        check_writable(tmp_path / "a" / "b" / "out.csv")
    with pytest.raises(JumpoptError, match=f"{tmp_path} is not writable"):
        check_writable(tmp_path / "new", folder=True)
    assert asked == [tmp_path, tmp_path]
    (tmp_path / "a").mkdir()
    assert check_writable(tmp_path / "a" / "b" / "out.csv") == tmp_path / "a" / "b" / "out.csv"
    assert asked[-1] == tmp_path / "a"


def test_os_errors_name_the_path_and_leave_nothing(tmp_path):
    """An OS error of an atomic write (here the target is a folder) is a JumpoptError naming the path; the folder
    and its content are untouched and no temporary file is left."""
    target = tmp_path / "out.csv"
    target.mkdir()
    (target / "keep").write_text("kept")
    with pytest.raises(JumpoptError, match=f"{target}: cannot write"):
        write_text_atomic(target, "a,b\n")
    assert (target / "keep").read_text() == "kept"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["out.csv"]
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(JumpoptError, match=f"{afile / 'x.csv'}: cannot write"):
        write_text_atomic(afile / "x.csv", "a")


def test_figure_formats(tmp_path):
    """The suffix picks the format (none: PNG); an unknown suffix is refused before anything is drawn."""
    assert figure_format("a.PNG") == "png" and figure_format("fig") == "png" and figure_format("f.pdf") == "pdf"
    with pytest.raises(JumpoptError, match="unknown figure format 'txt'"):
        figure_format(tmp_path / "f.txt")
    plt = pytest.importorskip("matplotlib.pyplot")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    write_figure_atomic(tmp_path / "f.pdf", fig, dpi=50)
    write_figure_atomic(tmp_path / "f", fig, dpi=50)
    plt.close(fig)
    assert (tmp_path / "f.pdf").read_bytes()[:5] == b"%PDF-"
    assert (tmp_path / "f").read_bytes()[:4] == b"\x89PNG"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["f", "f.pdf"]
