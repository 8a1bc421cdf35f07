"""The config schema: strict loading with one-line errors, overrides, the resolved copy and its hash."""
import dataclasses

import pytest

from jumpopt.config import (
    config_hash,
    from_dict,
    load_config,
    loads_resolved,
    parse_value,
    resolved_toml,
    to_dict,
    with_overrides,
)
from jumpopt.errors import ConfigError

from conftest import CONFIGS


@pytest.mark.parametrize("data,needle", [
    ({"model": {"musle": "hill"}}, "model.musle: unknown key"),
    ({"integrator": {"dt": "fast"}}, "integrator.dt: expected a number"),
    ({"integrator": {"dt": -1e-5}}, "integrator.dt: expected a positive number"),
    ({"integrator": {"method": "euler"}}, "integrator.method: expected one of"),
    ({"model": {"pee": 1}}, "model.pee: expected true or false"),
    ({"stimulation": {"switch_times": [0.1, 0.2]}}, "stimulation.switch_times: expected 6 values"),
    ({"stimulation": {"switch_times": [0.1, 0.2, "a", 0, 0, 0]}}, "stimulation.switch_times[2]: expected a number"),
    ({"initial_state": {"mode": "explicit", "phi": [1, 2, 3, 4]}}, "initial_state.lcerel: required"),
    ({"model": {"parameter_set": "C"}}, "model.parameter_set: expected 'A', 'B' or an existing file"),
    ({"activation": {"tau_act": 0}}, "activation.tau_act: expected a positive number"),
    ({"integrator": {"lcerel_min": 1.2}}, "lcerel_min"),
    ({"model": "hill"}, "model: expected a [model] table"),
])
def test_bad_configs_name_the_field(data, needle):
    """Each malformed config raises one line that names the key."""
    with pytest.raises(ConfigError) as err:
        from_dict(data)
    message = str(err.value)
    assert needle in message and "\n" not in message


def test_missing_and_invalid_files(tmp_path):
    """A missing file and invalid TOML name the file."""
    with pytest.raises(ConfigError, match="nope.toml: config file not found"):
        load_config(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[model\n")
    with pytest.raises(ConfigError, match="bad.toml: not valid TOML"):
        load_config(bad)


def test_a_config_of_another_task_names_the_task(tmp_path):
    """A pendulum-test file given to a jump command, and a jump file to the pendulum and fibre tasks: one line
    naming the file, the task and its command; a jump file's unknown key is still the key's error."""
    from jumpopt.config import load_fibre_config
    from jumpopt.pendulum import load_pendulum_config
    pendulum, jump = CONFIGS / "pendulum-cp.toml", CONFIGS / "hill.toml"
    with pytest.raises(ConfigError) as err:
        load_config(pendulum)
    message = str(err.value)
    assert message.startswith(f"{pendulum}: a pendulum-test config, not a jump config (")
    assert "protocol, theta0 are pendulum-test keys" in message and "`jumpopt pendulum`" in message
    for load, task in ((load_pendulum_config, "pendulum-test"), (load_fibre_config, "fibre")):
        with pytest.raises(ConfigError, match=f"hill.toml: a jump config, not a {task} config .*jumpopt simulate"):
            load(jump)
    from jumpopt.config import PENDULUM_KEYS
    from jumpopt.pendulum.config import PendulumConfig
    assert PENDULUM_KEYS == {f.name for f in dataclasses.fields(PendulumConfig) if not f.metadata.get("internal")}
    typo = tmp_path / "typo.toml"
    typo.write_text("theta0 = 0.1\n" + jump.read_text())       # a jump file with one pendulum key is a jump file
    with pytest.raises(ConfigError, match="typo.toml: theta0: unknown key"):
        load_config(typo)


def test_defaults_and_types(hill_config):
    """Lists become tuples, defaults fill in, the shipped config is the 2019 variant."""
    assert hill_config.stimulation.switch_times == (0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184)
    assert hill_config.model.force_length == "quartic" and hill_config.integrator.method == "adaptive"
    assert from_dict({}).activation.tau_deact == 0.1


def test_resolved_copy_round_trips_and_hash_is_stable(hill_config, wong_config):
    """The resolved TOML reads back to an equal config with the same hash; any change changes the hash."""
    for cfg in (hill_config, wong_config):
        again = loads_resolved(resolved_toml(cfg), base_dir=cfg.base_dir)
        assert to_dict(again) == to_dict(cfg)
        assert config_hash(again) == config_hash(cfg)
    changed = with_overrides(hill_config, {"activation.tau_act": 0.081})
    assert config_hash(changed) != config_hash(hill_config)
    assert len(config_hash(hill_config)) == 16


def test_overrides(hill_config):
    """Dotted overrides replace one field and are validated; None restores the default."""
    cfg = with_overrides(hill_config, {"integrator.dt": 2e-6, "integrator.method": "heun"})
    assert cfg.integrator.dt == 2e-6 and cfg.integrator.method == "heun"
    assert with_overrides(cfg, {"integrator.dt": None}).integrator.dt == 1e-5
    with pytest.raises(ConfigError, match="integrator.dt: expected a number"):
        with_overrides(hill_config, {"integrator.dt": "x"})
    with pytest.raises(ConfigError, match="unknown section 'integ'"):
        with_overrides(hill_config, {"integ.dt": 1e-5})
    with pytest.raises(ConfigError, match=r"^run.checkpoint_seconds: expected a number >= 0, got -1.0$"):
        with_overrides(hill_config, {"run.checkpoint_seconds": -1})
    assert parse_value("1e-5") == 1e-5 and parse_value("heun") == "heun" and parse_value("[1, 2]") == [1, 2]
    assert parse_value("true") is True
    assert parse_value("/tmp/rates.toml") == "/tmp/rates.toml" and parse_value("data/a-b_c.toml") == "data/a-b_c.toml"
    with pytest.raises(ConfigError, match="cannot parse value '1x/2'"):
        parse_value("1x/2")


def test_parameter_set_from_file(tmp_path):
    """A parameter set can be a TOML file next to the config; its content enters the hash."""
    src = (CONFIGS.parent / "jumpopt" / "data" / "set_a.toml").read_text()
    (tmp_path / "mine.toml").write_text(src)
    (tmp_path / "c.toml").write_text('[model]\nparameter_set = "mine.toml"\n')
    cfg = load_config(tmp_path / "c.toml")
    h1 = config_hash(cfg)
    (tmp_path / "mine.toml").write_text(src.replace("fmax = [8000.0", "fmax = [8001.0"))
    assert config_hash(cfg) != h1


@pytest.mark.parametrize("edit,needle", [
    (lambda s: s.split("[muscles]")[0], "[muscles] table: missing"),
    (lambda s: s.replace("mass = [2.4675672, 7.0736927, 16.943962, 55.76702]", "mass = [2.47, 7.07]"),
     "segments.mass: expected 4 numbers, got [2.47, 7.07]"),
    (lambda s: s.replace("rm = 11.25", "rm = \"fast\""), "hatze.rm: expected a number, got 'fast'"),
    (lambda s: s.replace("[muscles.mtc_a2]\nankle", "[muscles.mtc_a2]\nankles"), "muscles.mtc_a2.ankle: missing"),
    (lambda s: s.replace('names = ["sol", "gas", "vas", "rec", "glu", "ham"]', "names = [1, 2, 3, 4, 5, 6]"),
     "muscles.names: expected 6 names"),
])
def test_a_malformed_parameter_set_file_names_the_key(tmp_path, edit, needle):
    """A parameter-set file without a table or key of the shipped sets, or with a value of another shape: one line
    naming the file and the key when the model is built (the shipped B, copied, builds as B)."""
    from jumpopt.model.params import build_model_arrays
    data = CONFIGS.parent / "jumpopt" / "data"
    (tmp_path / "mine.toml").write_text(edit((data / "set_a.toml").read_text()))
    (tmp_path / "b.toml").write_text((data / "set_b.toml").read_text())
    (tmp_path / "c.toml").write_text('[model]\nparameter_set = "mine.toml"\n')
    with pytest.raises(ConfigError) as err:
        build_model_arrays(load_config(tmp_path / "c.toml"))
    assert str(err.value).startswith(f"{tmp_path / 'mine.toml'}: ") and needle in str(err.value)
    assert "\n" not in str(err.value)
    copy_b = build_model_arrays(with_overrides(load_config(tmp_path / "c.toml"), {"model.parameter_set": "b.toml"}))
    shipped_b = build_model_arrays(from_dict({"model": {"parameter_set": "B"}}))
    assert (copy_b.sp == shipped_b.sp).all() and (copy_b.mp == shipped_b.mp).all()


def test_com_distance_overrides_the_parameter_sets_d(wong_config):
    """model.com_distance replaces the set's d: wong2016 carries the C header's d4 = 0.292168 m (docs/model.md §1)."""
    from jumpopt.model.params import SP_D
    from jumpopt.simulate import Simulator
    assert wong_config.model.com_distance == (0.12, 0.2523, 0.2524, 0.292168)
    c_code = Simulator(wong_config)
    set_b = Simulator(with_overrides(wong_config, {"model.com_distance": None}))
    assert list(c_code.arrays.sp[SP_D:SP_D + 4]) == [0.12, 0.2523, 0.2524, 0.292168]
    assert set_b.arrays.sp[SP_D + 3] == 0.2922
    dh = c_code.run(record=False).height - set_b.run(record=False).height
    assert -5e-5 < dh < -1e-5          # a 32 um shorter HAT COM distance lowers the peak by about 2e-5 m
    with pytest.raises(ConfigError, match=r"^model.com_distance: expected 4 values, got 3$"):
        with_overrides(wong_config, {"model.com_distance": [0.1, 0.2, 0.3]})
    with pytest.raises(ConfigError, match=r"^model.com_distance\[3\]: expected a positive number"):
        with_overrides(wong_config, {"model.com_distance": [0.1, 0.2, 0.3, -0.2]})
