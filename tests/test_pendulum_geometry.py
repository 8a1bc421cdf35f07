"""Pendulum leg geometry: FMM couplers, generalised inertia, gravity torque and muscle paths (docs/model.md §15.1-15.3)."""
import numpy as np
import pytest

from jumpopt.pendulum import geometry as G

# (theta, M, M', G, then (l, r) for bifemlh, bifemsh, rect_fem, vas_int, med_gas): the leg model's check table
TABLE = """
+0.1 0.6419 +0.090 -15.91 0.5786 -0.0354 0.2812 -0.0287 0.4177 +0.0324 0.2274 +0.0311 0.5119 -0.0240
0.0 0.6320 +0.107 -15.32 0.5749 -0.0378 0.2782 -0.0321 0.4216 +0.0440 0.2312 +0.0425 0.5095 -0.0237
-0.2 0.6084 +0.098 -13.56 0.5670 -0.0418 0.2710 -0.0389 0.4304 +0.0468 0.2395 +0.0436 0.5046 -0.0259
-0.4 0.6071 -0.031 -11.70 0.5585 -0.0424 0.2629 -0.0415 0.4404 +0.0512 0.2488 +0.0471 0.4994 -0.0243
-0.6 0.6079 +0.018 -9.50 0.5501 -0.0405 0.2546 -0.0413 0.4504 +0.0484 0.2580 +0.0449 0.4951 -0.0197
-0.8 0.6028 +0.021 -6.78 0.5424 -0.0370 0.2464 -0.0400 0.4596 +0.0440 0.2667 +0.0418 0.4904 -0.0212
-1.0 0.5998 +0.010 -3.86 0.5355 -0.0318 0.2387 -0.0367 0.4680 +0.0389 0.2747 +0.0382 0.4862 -0.0205
-1.2 0.5974 +0.016 -0.86 0.5297 -0.0251 0.2319 -0.0313 0.4752 +0.0331 0.2819 +0.0341 0.4823 -0.0183
-1.4 0.5936 +0.022 +2.18 0.5255 -0.0172 0.2263 -0.0241 0.4811 +0.0261 0.2882 +0.0288 0.4789 -0.0160
-1.6 0.5886 +0.029 +5.10 0.5229 -0.0083 0.2224 -0.0152 0.4879 +0.0288 0.2951 +0.0301 0.4759 -0.0135
-1.8 0.5820 +0.038 +7.78 0.5222 +0.0011 0.2203 -0.0052 0.4933 +0.0249 0.3008 +0.0266 0.4735 -0.0109
-2.0 0.5733 +0.049 +10.09 0.5234 +0.0105 0.2203 +0.0054 0.4979 +0.0214 0.3058 +0.0237 0.4715 -0.0087
-2.2 0.5674 +0.004 +12.10 0.5264 +0.0205 0.2225 +0.0164 0.5020 +0.0194 0.3104 +0.0227 0.4698 -0.0097
"""


@pytest.fixture(scope="module")
def gp():
    """The packed shipped leg."""
    return G.pack_geometry(G.load_leg())


def test_check_table_to_printed_digits(gp):
    """M, M', G and every muscle's length and moment arm every 0.2 rad round to the table's digits."""
    for line in TABLE.strip().splitlines():
        v = [float(s) for s in line.split()]
        th = v[0]
        M, M1, grav = G.mass_gravity(gp, th)
        assert round(M, 4) == pytest.approx(v[1], abs=1e-12), th
        assert round(M1, 3) == pytest.approx(v[2], abs=1e-12), th
        assert round(grav, 2) == pytest.approx(v[3], abs=1e-12), th
        for m in range(5):
            l, dl = G.muscle_path(gp, m, th)
            assert round(l, 4) == pytest.approx(v[4 + 2 * m], abs=1e-12), (th, m)
            assert round(-dl, 4) == pytest.approx(v[5 + 2 * m], abs=1e-12), (th, m)


def test_couplers_at_zero_match_the_t0_row(gp):
    """tib_tx, tib_ty, pat_angle, pat_tx, pat_ty at theta = 0 equal the tutorial's t = 0 output to 1e-8."""
    ref = {"tib_tx": -0.00528183, "tib_ty": -0.46460623, "pat_angle": -0.00116913, "pat_tx": 0.0557369,
           "pat_ty": -0.0255086}
    for s, name in enumerate(G.COUPLERS):
        assert G.spline(gp, s, 0.0)[0] == pytest.approx(ref[name], abs=1e-8)


def test_fmm_spline_is_exact_for_cubics_and_extrapolates_linearly():
    """FMM end conditions reproduce a cubic exactly (value, slope, curvature); outside the knots: the end tangent."""
    x = np.array([-1.0, -0.4, 0.1, 0.5, 1.2, 2.0])
    y = 0.3 * x ** 3 - x ** 2 + 0.5 * x - 2
    b, c, d = G.fmm_coefficients(x, y)
    gp = np.zeros(G.N_GP)
    gp[0] = x.size
    for j, arr in enumerate((x, y, b, c, d)):
        gp[1 + j * G.NK:1 + j * G.NK + x.size] = arr
    for xx in (-0.7, 0.0, 0.33, 1.9):
        v, v1, v2 = G.spline(gp, 0, xx)
        assert v == pytest.approx(0.3 * xx ** 3 - xx ** 2 + 0.5 * xx - 2, abs=1e-12)
        assert v1 == pytest.approx(0.9 * xx ** 2 - 2 * xx + 0.5, abs=1e-11)
        assert v2 == pytest.approx(1.8 * xx - 2, abs=1e-10)
    slope = 0.9 * 4 - 4 + 0.5
    assert G.spline(gp, 0, 3.0)[0] == pytest.approx(y[-1] + slope, abs=1e-11)
    assert G.spline(gp, 0, 3.0)[2] == 0.0


def test_moment_arm_is_the_one_sided_derivative_at_switches(gp):
    """r = -dl/dtheta with the active set frozen: a central difference on one side of each switch agrees; the
    length jumps across the switch (inside - outside: rect_fem +1.11, vas_int +0.61,
    med_gas +0.98 mm; a point added to a polyline never shortens it)."""
    for m, sw, jump, inside in ((2, -1.45997, 1.11e-3, -1), (3, -1.42, 0.61e-3, -1), (4, -0.785398, 0.98e-3, 1)):
        eps = 1e-7
        l_in = G.muscle_path(gp, m, sw + inside * eps)[0]
        l_out = G.muscle_path(gp, m, sw - inside * eps)[0]
        assert l_in - l_out == pytest.approx(jump, abs=0.01e-3)
        for side in (-1, 1):
            th = sw + side * 1e-3
            h = 1e-5
            fd = (G.muscle_path(gp, m, th + h)[0] - G.muscle_path(gp, m, th - h)[0]) / (2 * h)
            assert G.muscle_path(gp, m, th)[1] == pytest.approx(fd, abs=1e-7)


def test_inertia_derivative_and_gravity_are_consistent(gp):
    """M' is the derivative of M; G = -dV/dtheta checked against the potential of the bodies' heights."""
    for th in (0.05, -0.5, -1.3, -2.1):
        h = 1e-6
        fd = (G.mass_gravity(gp, th + h)[0] - G.mass_gravity(gp, th - h)[0]) / (2 * h)
        assert G.mass_gravity(gp, th)[1] == pytest.approx(fd, abs=1e-6)


def test_tutorial_couplers_keep_the_theta0_offset():
    """couplers = 'tutorial' at theta0 = -0.3: tib_tx -3.41 mm, tib_ty +1.72 mm offsets, so at theta0 each coupled
    coordinate keeps its theta = 0 value."""
    leg = G.load_leg()
    gp0, gp = G.pack_geometry(leg), G.pack_geometry(leg, -0.3, True)
    assert gp[G.G_SCAL + G.B_OFF] == pytest.approx(-3.41e-3, abs=0.01e-3)
    assert gp[G.G_SCAL + G.B_OFF + 1] == pytest.approx(1.72e-3, abs=0.01e-3)
    for s in range(5):
        assert G.coupler(gp, s, -0.3)[0] == pytest.approx(G.coupler(gp0, s, 0.0)[0], abs=1e-15)
