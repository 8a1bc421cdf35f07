"""jumpopt fibre: protocols, JSON keys, trajectory columns, one-line errors with exit code 2."""
import json

import pandas as pd
import pytest

from jumpopt.cli import main
from jumpopt.model.biophysical import TUTORIAL


def call(capsys, *argv):
    """Run the CLI in-process: (exit code, stdout, stderr)."""
    try:
        code = main(list(argv))
    except SystemExit as exc:
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


def test_stretch_json_and_trajectory(capsys, tmp_path):
    """--json has the stretch keys; --out holds t, length, velocity, force and the DM states."""
    out = tmp_path / "s.parquet"
    code, stdout, err = call(capsys, "fibre", "stretch", "--ce", "biophysical-dm", "--json", "--out", str(out),
                             "--set", "protocol.tiso=2", "--set", "protocol.thold=1")
    assert code == 0, err
    data = json.loads(stdout)
    assert set(data) == {"ce", "protocol", "isometric_force", "peak_force", "srs", "srs_repeat"}
    assert data["ce"] == "biophysical-dm" and data["protocol"] == "stretch"
    assert abs(data["isometric_force"] - 1.0004) < 2e-4 and data["peak_force"] > 1.5
    traj = pd.read_parquet(out)
    assert list(traj.columns[:4]) == ["t", "length", "velocity", "force"]
    for col in ("Non", "DRX", "Q0", "Q1", "Q2"):
        assert col in traj.columns
    assert traj["length"].max() == pytest.approx(0.0383)
    assert traj["velocity"].max() == pytest.approx(0.4545)


def test_curve_protocols_report_x_and_force(capsys):
    """isometric with --lengths, and fpca for Hill (force against activation: q f_L at the reference length)."""
    code, stdout, err = call(capsys, "fibre", "isometric", "--ce", "hill", "--json", "--lengths=-0.1,0,0.2",
                             "--set", "protocol.tiso=0.5")
    assert code == 0, err
    data = json.loads(stdout)
    assert data["x"] == [-0.1, 0.0, 0.2] and len(data["force"]) == 3
    assert data["force"][1] == pytest.approx(1.0, abs=1e-6)
    code, stdout, err = call(capsys, "fibre", "fpca", "--ce", "hill", "--json", "--set", "protocol.tiso=0.5",
                             "--set", "protocol.acts=[0.25, 0.5, 1.0]")
    assert code == 0, err
    data = json.loads(stdout)
    assert data["force"] == pytest.approx([0.25, 0.5, 1.0], abs=1e-6)


@pytest.mark.parametrize("argv, needle", [
    (("fibre", "jog", "--ce", "hill"), "jog"),
    (("fibre", "stretch", "--ce", "hux"), "hux"),
    (("fibre", "stretch", "--ce", "hill", "--set", "protocol.speed=1"), "protocol.speed"),
    (("fibre", "stretch", "--ce", "biophysical-dm", "--params", "{bad_name}"), "koop"),
    (("fibre", "stretch", "--ce", "biophysical-dm", "--params", "{malformed}"), "TOML"),
])
def test_bad_input_is_one_line_exit_2(capsys, tmp_path, argv, needle):
    """Unknown protocol, CE, config key, parameter name and a malformed parameter file: one line, exit 2."""
    bad = tmp_path / "bad.toml"
    bad.write_text(TUTORIAL.read_text().replace("kcoop =", "koop ="))
    mal = tmp_path / "mal.toml"
    mal.write_text("[parameters\nf = 1")
    argv = [a.format(bad_name=bad, malformed=mal) for a in argv]
    code, _, err = call(capsys, *argv)
    assert code == 2
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err
