"""Force laws of the VE models against the sources' equations (Wen, thesis; Bouri 2024)."""

import math

import numpy as np
import pytest

from virtual_env.models import MBK, TwoSpring, Wall, colgate_passivity_damping, zoh_second_order

# Wen's thesis section 5.3.1: two identical springs, K = 458 N/m, L = 10 cm, at 60 deg.
SPRING_K = 458.0
SPRING_L = 0.10
SPRING_ANGLE_DEG = 60.0


# ------------------------------------------------------------------------------------ M-B-K ----

@pytest.mark.parametrize(
    ('K', 'x0', 'x'),
    [
        (200.0, (0.30, 0.05), (0.32, 0.05)),
        (200.0, (0.30, 0.05), (0.27, 0.09)),
        ((458.0, 1000.0), (0.35, -0.02), (0.33, 0.01)),
        (10000.0, (0.30, 0.0), (0.323, 0.0)),   # thesis 5.4.6: 0.023 m into K = 10000 -> 230 N
    ],
)
def test_mbk_static_force_is_k_times_x0_minus_x(K, x0, x):
    """Thesis 5.4.1: at rest (xd = 0) eq 3.10 reduces to F_h = K (X0 - X)."""
    k = np.broadcast_to(np.asarray(K, dtype=float), (2,))
    env = MBK(M=np.array([2.0, 2.0]), B=np.array([30.0, 30.0]), K=k, x0=np.array(x0))
    expected = k * (np.array(x0) - np.array(x))
    np.testing.assert_allclose(env.force(np.array(x), np.zeros(2)), expected, rtol=1e-12)


def test_mbk_static_force_of_the_stiff_environment():
    """Thesis 5.4.6 reports about 220 N for 0.023 m into K = 10000 N/m; K d = 230 N."""
    env = MBK(np.ones(2), np.zeros(2), np.full(2, 10000.0), np.array([0.30, 0.0]))
    assert env.force(np.array([0.323, 0.0]), np.zeros(2))[0] == pytest.approx(-230.0, rel=1e-9)


def test_mbk_damping_and_desired_acceleration():
    """Eq 3.10 / 3.19 (errata): x_dd_d = M^-1 (F_hand - B xd - K (x - x0)), per axis.

    By hand, x-axis: M = 2, B = 30, K = 200, x - x0 = 0.01, xd = 0.1, F_hand = 5:
    F_e = -30 * 0.1 - 200 * 0.01 = -5 N; x_dd_d = (5 - 5) / 2 = 0 m/s^2.
    y-axis: M = 4, B = 44, K = 200, y - y0 = -0.02, yd = 0.05, F_hand = -1:
    F_e = -44 * 0.05 + 200 * 0.02 = 1.8 N; y_dd_d = (-1 + 1.8) / 4 = 0.2 m/s^2.
    """
    env = MBK(np.array([2.0, 4.0]), np.array([30.0, 44.0]), np.array([200.0, 200.0]),
              np.array([0.30, 0.10]))
    x, xd, f = np.array([0.31, 0.08]), np.array([0.1, 0.05]), np.array([5.0, -1.0])
    np.testing.assert_allclose(env.force(x, xd), [-5.0, 1.8], atol=1e-12)
    np.testing.assert_allclose(env.desired_acceleration(x, xd, f), [0.0, 0.2], atol=1e-12)
    assert env.potential_energy(x) == pytest.approx(0.5 * 200 * (0.01**2 + 0.02**2), rel=1e-12)


def test_zoh_matches_the_exponential_of_the_undamped_oscillator():
    """Phi of m x_dd + k x = u is the rotation [[cos wT, sin wT / w], [-w sin wT, cos wT]]."""
    m, k, dt = 2.0, 200.0, 0.01
    w = math.sqrt(k / m)
    phi, gamma = zoh_second_order(m, 0.0, k, dt)
    np.testing.assert_allclose(
        phi, [[math.cos(w * dt), math.sin(w * dt) / w], [-w * math.sin(w * dt), math.cos(w * dt)]],
        rtol=1e-12)
    # Gamma = int_0^T e^{At} g dt with g = [0, 1/m]: [(1 - cos wT) / k, sin wT / (m w)].
    np.testing.assert_allclose(gamma, [(1 - math.cos(w * dt)) / k, math.sin(w * dt) / (m * w)],
                               rtol=1e-12)


# ------------------------------------------------------------------------------- two springs ---

def _thesis_springs(start=(0.0, 0.0)):
    return TwoSpring(SPRING_K, SPRING_L, SPRING_ANGLE_DEG, np.array(start))


@pytest.mark.parametrize(
    ('displacement', 'expected'),
    [
        # Working (start s = 0; anchors A1 = L (cos 60, sin 60) = (0.05, 0.086603),
        # A2 = (0.05, -0.086603); r_i = x - A_i; f_i = -k (|r_i| - L) r_i / |r_i|):
        #
        # dx = (-0.05, 0): r1 = (-0.1, -0.086603), |r1|^2 = 0.01 + 0.0075 = 0.0175,
        #   |r1| = 0.05 sqrt 7 = 0.132288, dL1 = 0.032288, k dL1 = 14.78771 N,
        #   u1 = r1/|r1| = (-0.755929, -0.654654), f1 = (11.17845, 9.68083);
        #   spring 2 is the mirror image: f2 = (11.17845, -9.68083).
        #   F = (22.35691, 0); closed form F_x = 2 k L (1 - 2/sqrt 7) = 22.35691 N.
        ((-0.05, 0.0), (22.35691, 0.0)),
        # dx = (0, 0.05): r1 = (-0.05, -0.036603), |r1|^2 = 0.0025 + 0.0013397 = 0.0038397,
        #   |r1| = 0.061966, dL1 = -0.038034 (compressed), k dL1 = -17.41972 N,
        #   u1 = (-0.806898, -0.590690), f1 = -k dL1 u1 = (-14.05594, -10.28966);
        #   r2 = (-0.05, 0.136603), |r2|^2 = 0.0025 + 0.0186603 = 0.0211603, |r2| = 0.145466,
        #   dL2 = 0.045466, k dL2 = 20.82327 N, u2 = (-0.343724, 0.939071),
        #   f2 = (7.15745, -19.55452).  F = (-6.89849, -29.84418).
        ((0.0, 0.05), (-6.89849, -29.84418)),
        # dx = (0.03, -0.04): r1 = (-0.02, -0.126603), |r1|^2 = 0.0004 + 0.0160282 = 0.0164282,
        #   |r1| = 0.128173, dL1 = 0.028173, k dL1 = 12.90303 N, u1 = (-0.156040, -0.987751),
        #   f1 = (2.01338, 12.74498); r2 = (-0.02, 0.046603), |r2|^2 = 0.0004 + 0.0021718
        #   = 0.0025718, |r2| = 0.050713, dL2 = -0.049287, k dL2 = -22.57350 N,
        #   u2 = (-0.394377, 0.918949), f2 = (-8.90247, 20.74389).  F = (-6.88909, 33.48886).
        ((0.03, -0.04), (-6.88909, 33.48886)),
        # dx = (-0.05, 0.03): r1 = (-0.1, -0.056603), |r1|^2 = 0.01 + 0.0032039 = 0.0132039,
        #   |r1| = 0.114908, dL1 = 0.014908, k dL1 = 6.82786 N, u1 = (-0.870261, -0.492590),
        #   f1 = (5.94203, 3.36334); r2 = (-0.1, 0.116603), |r2|^2 = 0.01 + 0.0135962
        #   = 0.0235962, |r2| = 0.153610, dL2 = 0.053610, k dL2 = 24.55356 N,
        #   u2 = (-0.650998, 0.759080), f2 = (15.98431, -18.63811).  F = (21.92633, -15.27477).
        ((-0.05, 0.03), (21.92633, -15.27477)),
    ],
)
def test_two_spring_force_worked_by_hand(displacement, expected):
    """Exact geometry of fig 5.4 (eqs 5.1-5.6 re-derived), against the working above.

    The extracted eqs 5.1-5.4 take the spring directions from arctg of a ratio (which loses the
    quadrant) and mix sin/cos of theta between the two springs; the working uses vectors.
    """
    start = np.array([0.33, 0.06])
    env = _thesis_springs(start)
    f = env.force(start + np.array(displacement))
    np.testing.assert_allclose(f, expected, atol=2e-5)


def test_two_spring_is_zero_at_the_start_point_and_both_springs_at_rest_length():
    env = _thesis_springs((0.36, 0.07))
    np.testing.assert_allclose(env.elongations(np.array([0.36, 0.07])), [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(env.force(np.array([0.36, 0.07])), [0.0, 0.0], atol=1e-12)


def test_two_spring_small_displacement_stiffness():
    """Linearised at the start: stiffness sum_i k u_i u_i^T with u_i = (cos a, +-sin a).

    The off-diagonal terms cancel: [[2 k cos^2 a, 0], [0, 2 k sin^2 a]]
    = diag(2 * 458 * 0.25, 2 * 458 * 0.75) = diag(229, 687) N/m for k = 458, a = 60 deg.
    """
    env = _thesis_springs()
    h = 1e-7
    jac = np.column_stack([(env.force(np.array(e) * h) - env.force(-np.array(e) * h)) / (2 * h)
                           for e in ((1.0, 0.0), (0.0, 1.0))])
    np.testing.assert_allclose(-jac, [[229.0, 0.0], [0.0, 687.0]], rtol=1e-6, atol=1e-4)


def test_two_spring_force_is_minus_the_gradient_of_its_potential():
    env = _thesis_springs((0.3, 0.05))
    h = 1e-7
    for x in ([0.25, 0.10], [0.34, 0.01], [0.31, 0.09]):
        x = np.array(x)
        grad = [(env.potential_energy(x + e * h) - env.potential_energy(x - e * h)) / (2 * h)
                for e in np.eye(2)]
        np.testing.assert_allclose(env.force(x), -np.array(grad), rtol=1e-6)


def test_two_spring_damping_term():
    env = TwoSpring(SPRING_K, SPRING_L, SPRING_ANGLE_DEG, np.zeros(2), B=np.array([3.0, 5.0]))
    np.testing.assert_allclose(env.force(np.zeros(2), np.array([0.1, -0.2])), [-0.3, 1.0],
                               atol=1e-12)


# Table 5.2 of Wen's thesis: position (X, Y) [m], theoretical force magnitude [N].
TABLE_5_2 = [
    (0.3624, 0.07919, 23.1033),
    (0.353, 0.09599, 32.6553),
    (0.343, 0.1046, 41.087),
    (0.3443, 0.1167, 44.043),
    (0.3379, 0.1186, 48.587),
    (0.3504, 0.09359, 33.506),
    (0.3608, 0.1089, 32.082),
    (0.3528, 0.1286, 43.032),
]
# Start point that best reproduces Table 5.2 (least squares on the 8 magnitudes) [m].
TABLE_5_2_START = (0.411, 0.0597)


def test_two_spring_reproduces_table_5_2_magnitudes_within_two_percent():
    """Table 5.2 check: no start point reproduces the magnitudes exactly; this one comes closest.

    The thesis does not give the start point. A least-squares fit of the start point on the
    eight magnitudes, with the exact geometry, k = 458 N/m, L = 0.10 m and the springs at
    +-60 deg to the x axis of the base frame, gives s = (0.411, 0.0597) m (anchors at
    (0.461, 0.1463) and (0.461, -0.0269) m; the mirror start (0.511, 0.0597) m has the same
    anchors and the same magnitudes). It leaves at most 0.44 N (1.9 %) of difference, above what
    the 3-4 digits of the positions explain (<= 0.33 N), so the table was probably computed with
    slightly different positions or start points. Reading theta = 60 deg from the y axis
    (spring_angle_deg = 30, as the extracted eqs 5.1-5.4 suggest) fits far worse (2.5 N at best),
    hence the +-60 deg to the x axis here. The start point lies beyond the arm's reach
    (0.415 m > L1 + L2 = 0.381 m), another sign that the printed positions and the start point
    are not in the same frame; the magnitudes are reproduced to within the thesis' own 4-16 %
    measurement errors.
    """
    env = _thesis_springs(TABLE_5_2_START)
    for x, y, magnitude in TABLE_5_2:
        f = np.linalg.norm(env.force(np.array([x, y])))
        assert f == pytest.approx(magnitude, rel=0.02, abs=0.45), (x, y)


def test_two_spring_thirty_degree_reading_does_not_fit_table_5_2():
    """The alternative reading (springs at +-30 deg to x) misses Table 5.2 by > 2 N somewhere."""
    from scipy.optimize import least_squares

    def residuals(s, angle):
        env = TwoSpring(SPRING_K, SPRING_L, angle, np.asarray(s))
        return [np.linalg.norm(env.force(np.array([x, y]))) - m for x, y, m in TABLE_5_2]

    best = {}
    for angle in (30.0, 60.0):
        fits = [least_squares(residuals, s0, args=(angle,))
                for s0 in ([0.39, 0.06], [0.41, 0.06], [0.45, 0.08], [0.50, 0.05])]
        best[angle] = min(np.max(np.abs(f.fun)) for f in fits)
    assert best[60.0] < 0.45
    assert best[30.0] > 2.0


# ------------------------------------------------------------------------------------- wall ----

def _wall(K=2000.0, B=5.0):
    # Wall surface x = 0.30 m, free space at x < 0.30 (outward normal -x).
    return Wall(np.array([0.30, 0.0]), np.array([-2.0, 0.0]), K, B)


@pytest.mark.parametrize('x', [(0.25, 0.0), (0.2999, 0.3), (0.30, -0.1)])
def test_wall_is_zero_outside_whatever_the_history(x):
    wall = _wall()
    for previous in (None, 0.0, 0.01):
        f, d = wall.force(np.array(x), previous, 1e-3)
        np.testing.assert_array_equal(f, [0.0, 0.0])
        assert d == 0.0


@pytest.mark.parametrize('depth', [1e-4, 0.005, 0.02])
def test_wall_is_k_times_depth_inside_at_rest(depth):
    wall = _wall()
    x = np.array([0.30 + depth, 0.07])
    f, d = wall.force(x, depth, 1e-3)   # at rest: previous penetration = current
    assert d == pytest.approx(depth, rel=1e-12)
    # pushes out of the wall, along the outward normal -x
    np.testing.assert_allclose(f, [-2000.0 * depth, 0.0], rtol=1e-12, atol=1e-15)
    assert wall.potential_energy(x) == pytest.approx(0.5 * 2000.0 * depth**2, rel=1e-12)


def test_wall_colgate_discrete_damper_sequence():
    """H(z) = K + B (z - 1)/(T z): F_k = K d_k + B (d_k - d_{k-1}) / T inside, 0 outside.

    By hand, K = 2000, B = 5, T = 1 ms, tool entering at 0.1 m/s then leaving:
    d = 0, 1e-4, 2e-4, 1e-4, 0(outside) -> F = 0, 0.2 + 0.5, 0.4 + 0.5, 0.2 - 0.5, 0 N
    (the penetration outside is 0, so the first contact sample sees d_{k-1} = 0).
    """
    wall = _wall()
    xs = [0.2999, 0.3001, 0.3002, 0.3001, 0.2998]
    expected = [0.0, 0.7, 0.9, -0.3, 0.0]
    previous = None
    for x, e in zip(xs, expected, strict=True):
        f, previous = wall.force(np.array([x, 0.0]), previous, 1e-3)
        assert -f[0] == pytest.approx(e, abs=1e-9)
        assert f[1] == 0.0


def test_wall_with_an_oblique_normal():
    """Normal (1, 1)/sqrt 2 through (0, 0): x = (-0.01, -0.01) is 0.01 sqrt 2 deep."""
    wall = Wall(np.zeros(2), np.array([1.0, 1.0]), 1000.0, 0.0)
    f, d = wall.force(np.array([-0.01, -0.01]), None, 1e-3)
    assert d == pytest.approx(0.01 * math.sqrt(2), rel=1e-12)
    np.testing.assert_allclose(f, [10.0, 10.0], rtol=1e-12)


def test_colgate_passivity_damping_equals_the_frequency_condition():
    """Colgate and Schenkel 1997 (as presented in Bouri 2024).

    sup_w T / (2 (1 - cos wT)) Re{(1 - e^-jwT) H(e^jwT)} = K T / 2 + |B|.
    """
    K, B, T = 5000.0, 3.0, 1e-3
    w = np.linspace(1e-3, math.pi / T, 20001)
    z = np.exp(1j * w * T)
    h = K + B * (z - 1) / (T * z)
    bound = np.max(T / (2 * (1 - np.cos(w * T))) * np.real((1 - 1 / z) * h))
    assert colgate_passivity_damping(K, B, T) == pytest.approx(bound, rel=1e-6)
    assert colgate_passivity_damping(K, -B, T) == pytest.approx(K * T / 2 + B, rel=1e-12)


def test_wall_filtered_velocity_is_the_backward_euler_low_pass():
    # Bouri 2024 (velocity filtering): v_k = a v_{k-1} + (1 - a)(d_k - d_{k-1}) / T with
    # a = tau / (tau + T), tau = 1 / (2 pi f_c); inside the wall F = K d + B v along n.
    wall = Wall((0.3, 0.0), (-1.0, 0.0), 1000.0, 20.0)
    T, fc = 1e-3, 30.0
    tau = 1.0 / (2.0 * math.pi * fc)
    a = tau / (tau + T)
    f, d, v = wall.force_filtered(np.array([0.302, 0.0]), 0.001, 0.5, T, fc)
    v_hand = a * 0.5 + (1 - a) * (0.002 - 0.001) / T
    assert d == pytest.approx(0.002)
    assert v == pytest.approx(v_hand, rel=1e-12)
    assert f == pytest.approx([-(1000.0 * 0.002 + 20.0 * v_hand), 0.0], rel=1e-12)
    assert wall.force_filtered(np.array([0.29, 0.0]), 0.001, 0.5, T, fc)[1:] == (0.0, 0.0)


def test_two_spring_in_plain_floats_is_the_vectorised_form_to_the_last_bit():
    # Wen, thesis eqs 5.1-5.6 as numpy writes them on arrays: r_i = x - A_i, |r_i|,
    # f_i = -k (|r_i| - L) r_i / |r_i|, F = f_1 + f_2 - B x_d, U = k sum (|r_i| - L)^2 / 2
    rng = np.random.default_rng(7)
    model = TwoSpring(k=200.0, rest_length=0.1, angle_deg=60.0, start=np.array([0.411, 0.0597]),
                      B=np.array([3.0, 5.0]))
    points = model.start + rng.normal(scale=[0.05, 0.05], size=(2000, 2))
    points[:3] = model.anchors[0], model.anchors[1], model.start  # a spring of zero length
    for x in points:
        xd = rng.normal(size=2)
        r = x[None, :] - model.anchors
        length = np.linalg.norm(r, axis=1)
        forces = np.zeros((2, 2))
        ok = length > 1e-12
        forces[ok] = (-model.k * (length[ok] - model.rest_length) / length[ok])[:, None] * r[ok]
        np.testing.assert_array_equal(model.spring_forces(x), forces)
        np.testing.assert_array_equal(model.force(x, xd), forces.sum(axis=0) - model.B * xd)
        np.testing.assert_array_equal(model.force(x), forces.sum(axis=0))
        dl = length - model.rest_length
        np.testing.assert_array_equal(model.elongations(x), dl)
        assert model.potential_energy(x) == float(0.5 * model.k * np.sum(dl * dl))
