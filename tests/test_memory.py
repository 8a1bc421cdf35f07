"""Memory limit: every size-deciding field is checked against run.memory_limit_gb before anything is allocated."""
import pytest

from jumpopt import memory
from jumpopt.config import load_config, with_overrides
from jumpopt.errors import ConfigError
from jumpopt.runner import optimize

from conftest import CONFIGS

MIB = 1.0 / 1024      # GiB


def config(name="hill.toml", **kv):
    """A shipped config with dotted overrides given as section__field."""
    return with_overrides(load_config(CONFIGS / name), {k.replace("__", "."): v for k, v in kv.items()})


def refused(base, field, big, small, limit_gb, named=None, **extra):
    """field = big is refused naming `named` (default field), the estimate and the limit; field = small passes."""
    extra = {"ga.max_generations": 10, **extra}          # a small memo, so the field's part dominates
    over = dict(extra, **{field: big, "run.memory_limit_gb": limit_gb})
    cfg = with_overrides(load_config(CONFIGS / base), {"run.memory_limit_gb": limit_gb, **extra,
                                                      field: small})
    assert memory.estimate(cfg) <= limit_gb * memory.GIB
    with pytest.raises(ConfigError, match=rf"^{named or field}\S*: needs about [0-9.e+]+ GiB .* above the memory "
                                          rf"limit of {limit_gb:.3g} GiB \(run.memory_limit_gb") as e:
        with_overrides(load_config(CONFIGS / base), over)
    assert "\n" not in str(e.value)


def test_huxley_dx_the_reported_case():
    """huxley.dx = 1e-7 (the 14.8 GiB MemoryError) is a one-line error under the default limit, before allocation."""
    with pytest.raises(ConfigError, match=r"^huxley.dx: needs about 8\d\d GiB \(1,981,000,002 bins per muscle"
                                          r".* \(half of this machine's memory"):
        config("huxley.toml", huxley__dx=1e-7)


def test_bins_are_those_of_the_grid_and_constants_match_the_kernels():
    """The bin count is bin_grid's (worst case over lcerel0); REC_COLUMNS and FAST_NH are the kernels'."""
    from jumpopt.model.huxley import bin_grid
    from jumpopt.simulate import ce_huxley_fast, integrators
    cfg = config("huxley.toml")
    hc, ic = cfg.huxley, cfg.integrator
    sizes = [bin_grid(l0, ic.lcerel_min, ic.lcerel_max, hc.sf, hc.dx, hc.eps).size for l0 in (0.5, 1.0, 1.3)]
    assert max(sizes) <= memory.huxley_bins(cfg) <= max(sizes) + 2
    assert memory.REC_COLUMNS == integrators.REC_COLS and memory.FAST_NH == ce_huxley_fast.NH


def test_huxley_dx():
    refused("huxley.toml", "huxley.dx", 1e-4, 1e-2, 20 * MIB)


def test_huxley_snapshot_every():
    refused("huxley.toml", "huxley.snapshot_every", 1, 0, 40 * MIB)


def test_integrator_dt_with_snapshots():
    """Heun's dt sets the number of snapshot rows (the field of that part is huxley.snapshot_every)."""
    refused("huxley.toml", "integrator.dt", 1e-7, 1e-5, 100 * MIB, "huxley.snapshot_every",
            **{"huxley.snapshot_every": 10_000})


def test_huxley_fast_window():
    refused("huxley-fast.toml", "huxley.fast_window", 10_000_000, 4000, 50 * MIB)


def test_integrator_record_dt():
    refused("hill.toml", "integrator.record_dt", 1e-8, 1e-3, 20 * MIB)


def test_t_after_last_switch_against_record_dt():
    """A window of 1e4 s at record_dt 1 ms: the trajectory part names integrator.record_dt."""
    refused("hill.toml", "integrator.t_after_last_switch", 1e4, 0.6, 50 * MIB, "integrator.record_dt")


def test_ga_population():
    refused("hill.toml", "ga.population", 10_000_000, 100, 100 * MIB, **{"ga.max_generations": 1})


def test_ga_memo():
    refused("hill.toml", "optimizer.max_evaluations", 10**9, 10**5, 200 * MIB, **{"ga.max_generations": 10**6})


def test_ga_bits_enters_the_estimate():
    """The genome bits of each individual count (6 bits bytes), so more bits need more memory."""
    a, b = config(ga__bits=8, ga__population=1000), config(ga__bits=32, ga__population=1000)
    assert memory.estimate(b) - memory.estimate(a) == pytest.approx(1000 * 4 * 6 * 24)


def test_memory_limit_field():
    """run.memory_limit_gb: positive; the default is half the machine's memory; it is left out of the hash."""
    from jumpopt.config import config_hash
    assert memory.limit_bytes(config()) == memory.machine_memory() / 2
    assert memory.limit_bytes(config(run__memory_limit_gb=2.0)) == 2 * memory.GIB
    assert config_hash(config(run__memory_limit_gb=2.0)) == config_hash(config())
    with pytest.raises(ConfigError, match=r"^run.memory_limit_gb: expected a positive number"):
        config(run__memory_limit_gb=0.0)


def test_optimize_counts_one_simulator_per_worker(tmp_path):
    """A limit that one simulator fits but 1 + 8 process workers do not: optimize refuses, nothing written."""
    cfg = config("huxley.toml", run__runs_dir=str(tmp_path), run__memory_limit_gb=40 * MIB, run__workers=8,
                 ga__max_generations=1)
    assert memory.estimate(cfg) < 40 * MIB * memory.GIB < memory.estimate(cfg, 9)
    with pytest.raises(ConfigError, match=r"^huxley.dx: needs about .* on 9 worker processes"):
        optimize(cfg)
    assert not any(tmp_path.iterdir())


def test_fibre_full_model_bins():
    """jumpopt fibre: biophysical.dx sets the full model's bins; a tiny dx is refused before allocation."""
    from jumpopt.config import load_fibre_config
    from jumpopt.fibre import run_protocol
    fc = load_fibre_config(overrides={"biophysical.dx": 1e-9, "protocol.tiso": 0.1, "protocol.thold": 0.1})
    with pytest.raises(ConfigError, match=r"^biophysical.dx: needs about [0-9.e+]+ GiB \([0-9,]+ bins.* above the "
                                          r"memory limit of [0-9.]+ GiB \(half of this machine's memory"):
        run_protocol("stretch", "biophysical", fc, None)


def test_fibre_record_rows():
    """jumpopt fibre: record_dt with dt sets the rows; refused under memory_limit_gb, the default passes."""
    from jumpopt.config import load_fibre_config
    from jumpopt.fibre import run_protocol
    over = {"biophysical.dt": 1e-9, "biophysical.record_dt": 1e-9, "biophysical.hold_fine": 1e-9,
            "protocol.tiso": 0.1, "protocol.thold": 0.1, "memory_limit_gb": 0.5}
    with pytest.raises(ConfigError, match=r"^biophysical.record_dt/biophysical.dt: needs about .* above the memory "
                                          r"limit of 0.5 GiB \(memory_limit_gb"):
        run_protocol("stretch", "biophysical", load_fibre_config(overrides=over), None)
    with pytest.raises(ConfigError, match=r"^memory_limit_gb: "):
        load_fibre_config(overrides={"memory_limit_gb": -1.0})
