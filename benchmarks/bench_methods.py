"""Work against accuracy of explicit Runge-Kutta pairs on the Hill push-off: is a pair other than DOPRI5 cheaper?

    python benchmarks/bench_methods.py [--tols 1e-8,2e-8] [--scipy]

Issue 10 names Tsit5 and DOP853 as levers; this script weighs them on the equations of tests/reference_model.py
(plain NumPy, none of jumpopt's physics), from the start and patterns of tests/test_against_scipy.py (P1-P3 good
jumps, P4-P5 with the PEE and heel spring engaged). Each pair runs in a small Python driver with the kernel's
step control (docs/model.md §8): pieces split at the switch times, h0 = 1e-5 s at every piece start, RMS error
norm over all 26 states scaled by atol + rtol max(|y0|, |y1|) with rtol = atol, h <- h min(5, max(0.2, 0.9
err^-1/5)), FSAL. Each run stops at the reference's take-off time, and its state there is compared with the
reference (scipy DOP853 at 1e-12): the height (COM y + vy^2/2g), the angles, angular velocities and lcerel.

Pairs: Dormand & Prince (1980), J. Comput. Appl. Math. 6:19-26 (DOPRI5, the kernel's); Tsitouras (2011), Comput.
Math. Appl. 62:770-775 (Tsit5, its Table 1 with the error weights b - b^). `--scipy` adds scipy's RK45 and DOP853
(Hairer, Norsett & Wanner, Solving ODEs I, §II.10) through `solve_ivp`, with scipy's own step control.
The measured figures are in docs/model.md §8.1 ("Other explicit pairs").
"""
import argparse
import importlib
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from jumpopt.config import load_config, with_overrides  # noqa: E402

from conftest import PHI0_KEPT  # noqa: E402
from reference_model import N_STATE, build_model, evaluate, height_of, initial_state, reference_jump  # noqa: E402


def dopri5():
    """(c, A, b, e) of DOPRI5: 7 stages, FSAL, e = b - b^ (order 5, embedded 4)."""
    c = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1, 1])
    A = np.zeros((7, 7))
    A[1, 0] = 1 / 5
    A[2, :2] = [3 / 40, 9 / 40]
    A[3, :3] = [44 / 45, -56 / 15, 32 / 9]
    A[4, :4] = [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]
    A[5, :5] = [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656]
    A[6, :6] = [35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84]
    b_hat = np.array([5179 / 57600, 0, 7571 / 16695, 393 / 640, -92097 / 339200, 187 / 2100, 1 / 40])
    return c, A, A[6].copy(), A[6] - b_hat


def tsit5():
    """(c, A, b, e) of Tsitouras' 5(4) pair: 7 stages, FSAL, the first column from the row sums."""
    c = np.array([0, 0.161, 0.327, 0.9, 0.9800255409045097, 1, 1])
    A = np.zeros((7, 7))
    A[2, 1] = 0.3354806554923570
    A[3, 1:3] = [-6.359448489975075, 4.362295432869581]
    A[4, 1:4] = [-11.74888356406283, 7.495539342889836, -0.09249506636175525]
    A[5, 1:5] = [-12.92096931784711, 8.159367898576159, -0.071584973281401, -0.02826905039406838]
    A[6, :6] = [0.09646076681806523, 0.01, 0.4798896504144996, 1.379008574103742, -3.290069515436081,
                2.324710524099774]
    A[1:6, 0] = c[1:6] - A[1:6, 1:].sum(axis=1)
    e = np.array([-0.00178001105222577714, -0.0008164344596567469, 0.007880878010261995, -0.1447110071732629,
                  0.5823571654525552, -0.45808210592918697, 1 / 66])
    return c, A, A[6].copy(), e


def integrate(pair, mdl, y0, stim0, T, t_end, tol, h0=1e-5):
    """The state at t_end and the rhs calls, with the kernel's step control (module docstring)."""
    c, A, b, e = pair
    edges = [0.0] + sorted({float(t) for t in T if 0.0 < t < t_end}) + [t_end]
    y, n_rhs = y0.copy(), 0
    for a, end in zip(edges[:-1], edges[1:]):
        stim = np.where(T <= a, 1.0, stim0)
        t, h = a, h0
        k = np.zeros((7, N_STATE))
        k[0] = evaluate(mdl, y, stim)["ydot"]
        n_rhs += 1
        while t < end:
            last = t + h >= end
            h = end - t if last else h
            for s in range(1, 7):
                k[s] = evaluate(mdl, y + h * (A[s, :s] @ k[:s]), stim)["ydot"]
            n_rhs += 6
            y1 = y + h * (b @ k)
            err = np.sqrt(np.mean((h * (e @ k) / (tol + tol * np.maximum(abs(y), abs(y1)))) ** 2))
            if err <= 1.0:
                t, y, k[0] = (end if last else t + h), y1, k[6]
                h *= min(5.0, max(0.2, 0.9 * max(err, 1e-10) ** -0.2))
            else:
                h *= max(0.2, 0.9 * err ** -0.2)
    return y, n_rhs


def errors(mdl, y, y_ref):
    """|Δheight| (m), max |Δφ| (rad), max |Δφ̇| (rad/s), max |Δlcerel| at the take-off time."""
    d = abs(y - y_ref)
    return abs(height_of(mdl, y) - height_of(mdl, y_ref)), d[0:4].max(), d[4:8].max(), d[14:20].max()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tols", default="1e-8,1.5e-8,2e-8,3e-8", help="rtol = atol values, comma-separated")
    ap.add_argument("--scipy", action="store_true", help="also scipy's RK45 and DOP853 (solve_ivp)")
    args = ap.parse_args()
    tols = [float(x) for x in args.tols.split(",")]
    cfg = with_overrides(load_config(ROOT / "configs" / "hill.toml"), PHI0_KEPT)
    mdl = build_model(cfg)
    y0, stim0 = initial_state(cfg)
    patterns = importlib.import_module("test_against_scipy").PATTERNS     # P1-P5 of the scipy agreement tests
    refs = {name: reference_jump(cfg, T) for name, T in patterns.items()}
    print("pair    rtol     rhs P1  P2  P3 (P1-P3)   P4   P5 | max over P1-P5: dheight  dphi     dphid    dlcerel")
    runs = [("DOPRI5", dopri5()), ("Tsit5", tsit5())] + ([("RK45", None), ("DOP853", None)] if args.scipy else [])
    for label, pair in runs:
        for tol in tols:
            rhs, worst = [], np.zeros(4)
            for name, T in patterns.items():
                ref = refs[name]
                if pair is None:
                    r = reference_jump(cfg, T, rtol=tol, atol=tol, method=label)
                    y, n = r["y"], r["nfev"]          # scipy's own stop: at its located take-off
                else:
                    y, n = integrate(pair, mdl, y0, stim0, np.asarray(T, float), ref["takeoff_time"], tol)
                rhs.append(n)
                worst = np.maximum(worst, errors(mdl, y, ref["y"]))
            print(f"{label:7s} {tol:.1e} {rhs[0]:6d} {rhs[1]:5d} {rhs[2]:5d} ({sum(rhs[:3]):5d}) {rhs[3]:6d} {rhs[4]:5d}"
                  f" | {worst[0]:.1e}  {worst[1]:.1e}  {worst[2]:.1e}  {worst[3]:.1e}", flush=True)


if __name__ == "__main__":
    main()
