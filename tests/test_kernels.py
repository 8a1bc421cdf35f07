"""The kernels' contract with the runtime (docs/model.md §8): step loops that allocate nothing, a finiteness check
that sees every NaN and inf, and kernels compiled for INTEGRATOR_SIG only."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from jumpopt.config import load_config
from jumpopt.simulate import Simulator, integrators as I

ROOT = Path(__file__).resolve().parents[1]

ALLOCATIONS = """
import json, sys
from numba.core.runtime import rtsys
from jumpopt.bench import P1, P2
from jumpopt.config import load_config, with_overrides
from jumpopt.simulate import Simulator
out = {}
for method in ("adaptive", "heun"):
    sim = Simulator(with_overrides(load_config(sys.argv[1]), {"integrator.method": method}))
    sim.run(P1, record=False)
    for name, T in (("P1", P1), ("P2", P2)):
        a = rtsys.get_allocation_stats().alloc
        r = sim.run(T, record=False)
        out[f"{method} {name}"] = [rtsys.get_allocation_stats().alloc - a, r.n_steps]
print(json.dumps(out))
"""


def allocation_counts(config):
    """{"METHOD P1|P2": [Numba allocations of one jump, steps]} for adaptive and Heun, in a fresh process."""
    env = dict(os.environ, NUMBA_NRT_STATS="1")
    res = subprocess.run([sys.executable, "-c", ALLOCATIONS, str(ROOT / "configs" / config)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_hill_step_loop_allocates_nothing():
    """Numba allocations per Hill jump (NRT statistics): a constant set of buffers, however many steps are taken.

    Before the step loops and the rhs were allocation-free, a jump on P1 made 1,497 allocations (one per rhs call).
    """
    counts = allocation_counts("hill.toml")
    for method in ("adaptive", "heun"):
        (a1, s1), (a2, s2) = counts[f"{method} P1"], counts[f"{method} P2"]
        assert s1 != s2                       # two different numbers of steps ...
        # ... the same few allocations: the buffers of one integration (31 since the W step's two matrices and
        # Heun's range table joined the 28 of before)
        assert a1 == a2 <= 31
    assert counts["heun P1"][1] > 100 * counts["heun P1"][0]


def test_huxley_fast_step_loop_allocates_nothing():
    """huxley-fast's advance allocates nothing either (docs/model.md §8, §11.2): the same buffers as a Hill jump.

    Before, its advance allocated six small arrays per accepted step (2,641 allocations on P1, 2,713 on P2).
    """
    counts = allocation_counts("huxley-fast.toml")
    for method in ("adaptive", "heun"):
        (a1, s1), (a2, s2) = counts[f"{method} P1"], counts[f"{method} P2"]
        assert s1 != s2
        assert a1 == a2 <= 31
    assert counts["heun P1"][1] > 100 * counts["heun P1"][0]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("where", [0, 1, 517, 999])
def test_all_finite_sum_sees_every_non_finite_entry(bad, where):
    """The vectorised check (reassociated sum of 0 x v) is False for a NaN or inf anywhere, True otherwise."""
    v = np.linspace(-1e300, 1e300, 1000)
    assert I.all_finite_sum(v)
    v[where] = bad
    assert not I.all_finite_sum(v)


def test_kernel_refuses_other_argument_types():
    """A run compiles the kernel's address form for ADDRESS_SIG only (switch times in float32 are an error, not a
    silent new compile), and not the INTEGRATOR_SIG kernel itself (docs/model.md §8)."""
    sim = Simulator(load_config(ROOT / "configs" / "hill.toml"))
    res = sim.run(None, record=False)
    assert res.status.name == "OK"
    at = I.address_kernel(sim.kernel)
    assert at is I.dopri5_at and len(sim.kernel.overloads) == 0
    model = (sim.arrays.sp, sim.mp.copy(), sim.setup.cp, sim.arrays.ip)
    args = [sim.rhs.address, sim.advance.address, model, sim.y0.copy(), sim.setup.z.copy(), np.zeros(6),
            sim.init.stim0, sim._options(0.5, False), sim.iopts, np.zeros((1, I.REC_COLS)), np.zeros((1, 1)),
            np.zeros(I.N_INFO), sim.fbuf, sim.ibuf]
    n_overloads = len(at.overloads)
    args[5] = np.zeros(6, dtype=np.float32)
    with pytest.raises(TypeError):
        at(*args)
    assert len(at.overloads) == n_overloads == 1


def test_entry_point_runs_equal_dispatcher_runs():
    """Runs after the first call the compiled entry point: the same bits as the type-checked first run, and a
    result's state arrays are its own (a later run does not overwrite them)."""
    from jumpopt.bench import P1, P2
    config = load_config(ROOT / "configs" / "hill.toml")
    sim = Simulator(config)
    first = sim.run(P1, record=False)                 # through the dispatcher
    assert sim.entry is not None
    kept = first.state["y"].copy()
    other = sim.run(P2, record=False)                 # through the entry point, another pattern
    again = sim.run(P1, record=False)
    fresh = Simulator(config).run(P1, record=False)
    for r in (again, fresh):
        assert (r.height, r.takeoff_time, r.n_steps, r.n_rhs) == (first.height, first.takeoff_time, first.n_steps,
                                                                  first.n_rhs)
        np.testing.assert_array_equal(r.state["y"], kept)
    np.testing.assert_array_equal(first.state["y"], kept)
    assert other.height != first.height
    np.testing.assert_array_equal(first.state["phi"], kept[:4])


def test_rest_clock_on_floats_equals_numpy_round():
    """rest_clock on Python floats gives numpy's np.round((T - t_off) / q) * q bit for bit: ties to even, signed
    zeros, values past 2^52 quanta and an overflow to inf (docs/model.md §8)."""
    from jumpopt.simulate import REST_CLOCK_QUANTUM as q, rest_clock
    cases = [[0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184], [(k + 0.5) * q for k in range(6)],
             [-(k + 0.5) * q + 0.0 for k in range(6)], [-0.3, -0.0, 0.0, 2.5 * q, -2.5 * q, 0.1],
             [0.2, 1e300, 4503599627370497.0 * q, 2.0 ** 52 * q + 0.5, 0.3, 0.2]]
    cases += np.random.default_rng(5).uniform(-0.1, 0.5, (200, 6)).tolist()
    for T in cases:
        t_off, rel = rest_clock(T)
        ref_off = max(min(T), 0.0)
        with np.errstate(over="ignore"):
            ref = np.round((np.array(T) - ref_off) / q) * q
        assert t_off == ref_off and rel.tobytes() == ref.tobytes(), T
    # ties go to even: 2.5 and 3.5 quanta after the first switch become 2 and 4
    t_off, rel = rest_clock([0.25, 0.25 + 3 * q, 0.5, 0.25 + 2.5 * q, 0.25 + 3.5 * q, 1.25])
    assert t_off == 0.25 and rel.tolist() == [0.0, 3 * q, 0.25, 2 * q, 4 * q, 1.0]


def test_recording_leaves_the_jump_bit_identical():
    """DOPRI5 forms its dense rows only for steps with an event or a trajectory row (docs/model.md §8): recording
    (rows in many steps) changes no height, count or state bit, on P1 and on a pattern that ends at a guard."""
    sim = Simulator(load_config(ROOT / "configs" / "hill.toml"))
    statuses = []
    for T in ((0.0556, 0.05, 0.0, 0.0285, 0.0, 0.0184), (0.43, 0.02, 0.31, 0.12, 0.47, 0.05)):
        a, b = sim.run(T, record=False), sim.run(T, record=True)
        statuses.append(str(a.status))
        assert (a.height, a.t_stop, a.n_steps, a.n_rhs, a.n_rejected) == (b.height, b.t_stop, b.n_steps, b.n_rhs,
                                                                          b.n_rejected)
        assert a.state["y"].tobytes() == b.state["y"].tobytes()
        assert b.trajectory["t"].iloc[-1] == b.t_stop and len(b.trajectory) > 100
    assert statuses[0] == "ok"


@njit(cache=True)
def _work_of(fbuf, ibuf, y_io, z_io, n_switch):
    """The Work and rhs scratch that an address kernel lays out in fbuf and ibuf (integrators.work_views)."""
    return I.work_views(fbuf, ibuf, y_io, z_io, n_switch)


@pytest.mark.parametrize("ny, nz", [(26, 0), (26, 13), (40, 200)])
def test_work_views_tile_the_buffers_exactly(ny, nz):
    """Every float and integer of work_buffers belongs to exactly one Work array or the scratch, and the views are
    initialised as new_work's arrays were (state copies, zeroed derivatives and diagnostics): the hand-written
    offsets of work_floats and work_views agree (docs/model.md §8)."""
    fbuf, ibuf = I.work_buffers(ny, nz, 6)
    fbuf[:], ibuf[:] = np.nan, -1
    y_io, z_io = np.arange(1.0, ny + 1.0), np.arange(2.0, nz + 2.0)
    wk, ws = _work_of(fbuf, ibuf, y_io, z_io, 6)
    for buf, views in ((fbuf, [a for a in wk if a.dtype == np.float64] + [ws]),
                       (ibuf, [a for a in wk if a.dtype == np.int64])):
        owner = np.zeros(buf.size, dtype=int)
        base = buf.__array_interface__["data"][0]
        for a in views:
            start = (a.__array_interface__["data"][0] - base) // buf.itemsize
            assert a.flags.c_contiguous and 0 <= start and start + a.size <= buf.size
            owner[start:start + a.size] += 1
        assert np.all(owner == 1)
    assert np.array_equal(wk.y, y_io) and np.array_equal(wk.y1, y_io) and np.array_equal(wk.z_new, z_io)
    assert not np.any(wk.k) and not np.any(wk.w0) and not np.any(wk.jd) and not np.any(wk.cnt)
    assert wk.k.shape == (7, ny) and wk.cont.shape == (5, ny) and wk.jc.shape == (I.NM, 5) and wk.stim.size == 6
