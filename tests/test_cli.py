"""The command line: JSON output of `simulate`, one-line errors with exit code 2."""
import json
import subprocess
import sys

import pandas as pd
import pytest

from conftest import CONFIGS


def run(*args):
    """Run the CLI in a subprocess."""
    return subprocess.run([sys.executable, "-m", "jumpopt.cli", *args], capture_output=True, text=True)


def test_simulate_json_prints_the_result(tmp_path):
    """`jumpopt simulate configs/hill.toml --json` prints the scalar result fields under their names."""
    out = tmp_path / "traj.parquet"
    p = run("simulate", str(CONFIGS / "hill.toml"), "--json", "--out", str(out))
    assert p.returncode == 0, p.stderr
    data = json.loads(p.stdout)
    for key in ("height", "height_above_standing", "takeoff_time", "pushoff_from_switch", "pushoff_from_motion",
                "ce_work", "status"):
        assert key in data
    assert data["status"] == "ok" and 1.4 < data["height"] < 1.6
    assert data["height_above_standing"] == pytest.approx(data["height"] - 1.0808, abs=1e-4)
    traj = pd.read_parquet(out)
    assert traj["t"].iloc[-1] == pytest.approx(data["takeoff_time"])
    assert list(traj.columns[:9]) == ["t", "phi1", "phi2", "phi3", "phi4", "phid1", "phid2", "phid3", "phid4"]
    for col in ("lcerel_sol", "vcerel_ham", "gamma_vas", "stim_rec", "q_glu", "fse_gas", "fce_vas", "fpe_sol",
                "lmtc_ham", "moment_ank", "moment_kne", "moment_hip", "moment_heel", "com_x", "com_y", "com_vy",
                "grf_x", "grf_y"):
        assert col in traj.columns


def test_switch_times_option_changes_the_jump():
    """--switch-times is used: a later vasti switch gives another height."""
    a = json.loads(run("simulate", str(CONFIGS / "hill.toml"), "--json").stdout)
    b = json.loads(run("simulate", str(CONFIGS / "hill.toml"), "--json", "--switch-times",
                       "0.0556,0.05,0.05,0.0285,0.0,0.0184").stdout)
    assert b["switch_times"][2] == 0.05 and abs(a["height"] - b["height"]) > 1e-3


def test_negative_values_reach_their_option():
    """A value that starts with a minus sign is the option's value, in the space form as in the = form."""
    from jumpopt.cli import _negative_values, build_parser
    argv = ["simulate", "c.toml", "--switch-times", "-0.01,0.05,0,0.03,0,0.02", "--dt", "-1e-5", "--json"]
    assert _negative_values(argv) == ["simulate", "c.toml", "--switch-times=-0.01,0.05,0,0.03,0,0.02",
                                      "--dt=-1e-5", "--json"]
    args = build_parser().parse_args(_negative_values(argv))
    assert args.switch_times == "-0.01,0.05,0,0.03,0,0.02" and args.dt == -1e-5
    assert _negative_values(["--set", "x=-1", "-h"]) == ["--set", "x=-1", "-h"]     # no number: left alone


def test_negative_switch_time_in_the_space_form_runs_that_jump():
    """`--switch-times -0.01,...` (soleus on before t = 0) gives the library's height for those times."""
    from jumpopt import simulate
    T = (-0.01, 0.05, 0.0, 0.0285, 0.0, 0.0184)
    p = run("simulate", str(CONFIGS / "hill.toml"), "--json", "--switch-times", ",".join(map(str, T)))
    assert p.returncode == 0, p.stderr
    cli = json.loads(p.stdout)
    assert cli["switch_times"] == list(T)
    assert cli["height"] == pytest.approx(simulate(CONFIGS / "hill.toml", T, record=False).height, abs=1e-12)


def test_integrator_heun_option_gives_the_heun_height():
    """--integrator heun --dt 2e-5: the library's Heun height, fixed steps of dt, within O(dt^2) of adaptive."""
    from jumpopt import simulate
    p = run("simulate", str(CONFIGS / "hill.toml"), "--json", "--integrator", "heun", "--dt", "2e-5")
    assert p.returncode == 0, p.stderr
    cli = json.loads(p.stdout)
    heun = simulate(CONFIGS / "hill.toml", integrator="heun", dt=2e-5, record=False)
    adaptive = simulate(CONFIGS / "hill.toml", record=False)
    assert cli["height"] == pytest.approx(heun.height, abs=1e-12) and cli["n_steps"] == heun.n_steps
    assert abs(cli["n_steps"] - cli["takeoff_time"] / 2e-5) <= 1 and cli["n_rejected"] == 0
    assert 1e-8 < abs(cli["height"] - adaptive.height) < 1e-5


@pytest.mark.parametrize("args,needle", [
    (("simulate", "missing.toml"), "missing.toml: config file not found"),
    (("simulate", str(CONFIGS / "hill.toml"), "--switch-times", "1,2"), "--switch-times: expected 6"),
    (("simulate", str(CONFIGS / "hill.toml"), "--dt", "abc"), "invalid float value"),
    (("simulate", str(CONFIGS / "hill.toml"), "--dt", "-1"), "integrator.dt: expected a positive number"),
    (("fit-fv", str(CONFIGS / "huxley.toml"), "--eps", "-0.1"), "--eps: expected a smoothing half-width in [0, 0.5) h"),
    (("fit-fv", str(CONFIGS / "huxley.toml"), "--v-min", "3", "--v-max", "1"), "expected v_min < v_max"),
])
def test_errors_are_one_line_exit_2(args, needle):
    """Bad input: one line on stderr naming the problem, exit code 2, no traceback."""
    p = run(*args)
    assert p.returncode == 2
    assert needle in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


def test_bad_output_paths_fail_before_any_work(tmp_path):
    """An --out or --plot that cannot be written (a file on its path, a folder at it, an unknown figure suffix) and a
    study folder that is a file: one line naming the path, exit code 2, before the simulation; nothing is created."""
    afile = tmp_path / "afile"
    afile.write_text("not a folder")
    hill = str(CONFIGS / "hill.toml")
    cases = [
        (("simulate", hill, "--out", str(afile / "x.parquet")), f"argument --out: {afile / 'x.parquet'}: cannot "
                                                                  f"write here, {afile} is a file"),
        (("simulate", hill, "--out", str(tmp_path)), f"argument --out: {tmp_path}: expected a file, found a folder"),
        (("simulate", hill, "--plot", str(tmp_path / "fig.txt")), "unknown figure format 'txt' (expected one of png"),
        (("pendulum", str(CONFIGS / "pendulum-td.toml"), "--plot", str(afile / "p.png")), f"{afile} is a file"),
        (("study", "convergence", str(CONFIGS / "huxley.toml"), "--out", str(afile)), "expected a folder, found a file"),
    ]
    for args, needle in cases:
        p = run(*args)
        assert p.returncode == 2, args
        assert needle in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert p.stdout == ""                       # no simulation ran
    assert sorted(x.name for x in tmp_path.iterdir()) == ["afile"] and afile.read_text() == "not a folder"


def test_plot_suffix_picks_the_format(tmp_path):
    """--plot writes the format its suffix names (SVG here; PNG without a suffix), atomically (no temporary left)."""
    svg, bare = tmp_path / "jump.svg", tmp_path / "jump"
    for path in (svg, bare):
        p = run("simulate", str(CONFIGS / "hill.toml"), "--plot", str(path))
        assert p.returncode == 0, p.stderr
    assert svg.read_text()[:200].lstrip().startswith("<?xml") and "<svg" in svg.read_text()[:2000]
    assert bare.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["jump", "jump.svg"]


def test_a_closed_pipe_ends_quietly():
    """`jumpopt simulate ... | head -1`: the reader of the output has left; no traceback, exit code 141 (SIGPIPE).

    The read end is closed at once, long before the child (which imports and simulates first) writes anything, so its
    first write meets a pipe without a reader whatever the timing."""
    p = subprocess.Popen([sys.executable, "-m", "jumpopt.cli", "simulate", str(CONFIGS / "hill.toml")],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 141 and "Traceback" not in err and err == ""


def test_fit_fv_json():
    """`jumpopt fit-fv` recovers the 2019 rates within 1 % and reports the RMS misfit."""
    p = run("fit-fv", str(CONFIGS / "hill.toml"), "--json")
    assert p.returncode == 0, p.stderr
    fit = json.loads(p.stdout)
    for key, paper in (("f1", 943.0), ("g2", 3023.0), ("g3", 1382.0)):
        assert fit[key] == pytest.approx(paper, rel=0.01)
    assert 0.02 < fit["rms"] < 0.035


def test_study_accuracy_cli(tmp_path):
    """`jumpopt study accuracy` writes the table and figure; huxley-fast is close to a coarse reference."""
    ref = tmp_path / "ref.toml"
    ref.write_text((CONFIGS / "huxley.toml").read_text().replace("dx = 0.01 ", "dx = 0.05 "))
    p = run("study", "accuracy", "--reference", str(ref), "--solvers", str(CONFIGS / "huxley-fast.toml"),
            "--only", "P1", "--out", str(tmp_path), "--no-progress")
    assert p.returncode == 0, p.stderr
    table = pd.read_parquet(tmp_path / "accuracy.parquet")
    assert list(table["solver"]) == ["huxley-fast"] and list(table["pattern"]) == ["P1"]
    assert abs(table["dheight"].iloc[0]) < 2e-3 and (tmp_path / "accuracy.png").stat().st_size > 10_000


def test_simulate_set_overrides_a_field():
    """`simulate --set` applies TOML values to dotted keys, like `optimize --set`."""
    p = run("simulate", str(CONFIGS / "hill.toml"), "--json", "--set", "stimulation.switch_times=[0.0556,0.05,0.05,"
            "0.0285,0.0,0.0184]", "--set", "integrator.record_dt=0")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["switch_times"][2] == 0.05


@pytest.mark.parametrize("argv", [
    ("simulate", str(CONFIGS / "hill.toml")),
    ("fit-fv", str(CONFIGS / "hill.toml")),
    ("optimize", str(CONFIGS / "quick.toml")),
    ("study", "convergence", str(CONFIGS / "huxley.toml")),
    ("study", "accuracy"),
])
def test_every_config_reading_subcommand_takes_set(argv):
    """Every subcommand that reads a config applies --set: a wrong key is its one-line error, exit 2."""
    p = run(*argv, "--set", "integrator.dt=-1")
    assert p.returncode == 2 and "integrator.dt: expected a positive number" in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1
