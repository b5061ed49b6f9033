"""The interaction force at a sample is the hand's impedance at the sample instant.

The operator model (Keemink et al. 2018, Fig. 5: ``Z_h = m_h s^2 + b_h s + k_h``) gives, with the
hand holding still at its start point ``x_0``, ``F_int(t_k) = m_h a(t_k) + b_h v(t_k) +
k_h (x(t_k) - x_0)``, with ``a(t_k)`` the acceleration at the sample instant.

The reference ``a(t_k)`` is taken independently of the device's own acceleration: a second
simulator steps the same held command in ``FINE`` samples of ``δ = 50 µs`` (its integration is then
exactly that of the first simulator with ``substeps = FINE``), and the fourth-order backward
difference of its tool velocities over the last ``4 δ`` before ``t_k`` gives ``a(t_k)``. Within a
sample the command is held, so ``a(t)`` is smooth there (except where Coulomb friction switches:
those samples are left out) and the difference's own error, ``δ⁴ a⁽⁵⁾ / 5``, is negligible
(halving δ shows it: the residual scales with δ, not δ⁴).

What remains is the plant's own discretisation: it holds the hand's force over each substep
(``ArmPlant.update``), so just before ``t_k`` the arm feels the hand force of ``t_k − δ``. That
changes the acceleration by at most the change of the hand force over one substep divided by the
total mass, hence the force by at most ``|ΔF_hand| ≈ (b_h |a| + k_h |v|) δ`` (the hand's mass is
part of the total), the per-sample tolerance used here, plus 1e-5 N for rounding. The acceleration
averaged over the last substep (half a substep behind the instant, the error this guards against)
is off by about ``m_h |a'| δ / 2``: tens of mN here for 50 µs, about 1 N for one 1 ms substep.
"""

from __future__ import annotations

import numpy as np
import pytest

from haptic_device_sim.device import DeviceConfig, DeviceSimulator

DT = 1e-3
FINE = 20
M_H, B_H, K_H = 1.2, 14.0, 450.0
ROUNDING_N = 1e-5


def _commands(n: int, seed: int = 3) -> np.ndarray:
    """Random steps of torque (each held one sample): a rich jerk at every sample instant."""
    rng = np.random.default_rng(seed)
    return rng.normal(0.0, 1.0, (n, 2)) * np.array([3.0, 0.4])


def _config(substeps: int, coulomb: tuple[float, float]) -> DeviceConfig:
    return DeviceConfig(
        substeps=substeps, noise_std_v=0.0, coulomb_friction=coulomb, m_h=M_H, b_h=B_H,
        k_h=K_H, initial_position=(0.3, 1.1), dac_bits=0,
    )


def _reference(commands: np.ndarray, coulomb):
    """Per sample k >= 1: tool position, velocity, the acceleration of the instant, a mask.

    The mask is True where both joints slide in one direction over the difference's window: where
    a joint comes to rest or reverses there, Coulomb friction makes ``a(t)`` jump inside it.
    Also returns the tool velocity one fine step before each t_k (for the late acceleration).
    """
    sim = DeviceSimulator(_config(1, coulomb))
    sim.reset()
    x, v, a, before, smooth = [], [], [], [], []
    delta = DT / FINE
    for tau in commands:
        vel, qd = [], []
        for _ in range(FINE):
            s = sim.update(tau, delta)
            vel.append(s.tool_velocity)
            qd.append(s.true_velocity)
        x.append(s.tool_position)
        v.append(s.tool_velocity)
        before.append(vel[-2])
        a.append((25.0 * vel[-1] - 48.0 * vel[-2] + 36.0 * vel[-3] - 16.0 * vel[-4]
                  + 3.0 * vel[-5]) / (12.0 * delta))
        signs = np.sign(np.array(qd[-6:]))
        smooth.append(bool(np.all(signs != 0) and np.all(signs == signs[0])))
    return np.array(x), np.array(v), np.array(a), np.array(before), np.array(smooth)


def _tolerance(a: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    """The hand force's change over one plant substep ``h`` (the hold), plus rounding [N]."""
    return (B_H * np.linalg.norm(a, axis=1) + K_H * np.linalg.norm(v, axis=1)) * h + ROUNDING_N


def _run(commands: np.ndarray, substeps: int, coulomb):
    sim = DeviceSimulator(_config(substeps, coulomb))
    x0 = sim.reset().tool_position.copy()
    samples = [sim.update(tau, DT) for tau in commands]
    return x0, samples


@pytest.mark.parametrize('coulomb', [(0.0, 0.0), (0.2, 0.03)], ids=['no_coulomb', 'coulomb'])
def test_interaction_force_at_the_sample_instant(coulomb):
    commands = _commands(300)
    x, v, a, v_before, smooth = _reference(commands, coulomb)
    assert smooth.sum() > 250
    x0, samples = _run(commands, FINE, coulomb)
    # Same integration as the reference: the same trajectory.
    np.testing.assert_allclose([s.tool_position for s in samples], x, rtol=0, atol=1e-12)
    forces = np.array([s.interaction_force for s in samples])
    accel = np.array([s.tool_acceleration for s in samples])
    expected = M_H * a + B_H * v + K_H * (x - x0)
    tol = _tolerance(a, v, DT / FINE)
    err = np.linalg.norm(forces - expected, axis=1)
    bad = smooth & (err >= tol)
    assert not bad.any(), (f'{int(bad.sum())} samples off, worst {err[smooth].max():.3g} N '
                           f'(tolerance there {tol[np.argmax(np.where(smooth, err, 0))]:.3g} N)')
    # The tool acceleration the device reports is that instant's too.
    acc_err = np.linalg.norm(accel - a, axis=1) * M_H
    assert np.all(acc_err[smooth] < tol[smooth])
    # The acceleration of the last fine step (half a step behind) fails by far.
    late = M_H * (v - v_before) / (DT / FINE) + B_H * v + K_H * (x - x0)
    late_err = np.linalg.norm(late - expected, axis=1)
    assert np.median(late_err[smooth] / tol[smooth]) > 10.0


def test_interaction_force_default_substeps():
    """With one substep (the default) the force is that of the instant to the hand's hold."""
    commands = _commands(300, seed=5)
    x, v, a, _, _ = _reference(commands, (0.0, 0.0))
    x0, samples = _run(commands, 1, (0.0, 0.0))
    forces = np.array([s.interaction_force for s in samples])
    expected = M_H * a + B_H * v + K_H * (x - x0)
    # Here the hold is a whole sample. Half a sample late, the force would be ~1 N off
    # (a 3 N m torque step through the 200 Hz torque loop); the largest tolerance is 0.07 N.
    err = np.linalg.norm(forces - expected, axis=1)
    tol = _tolerance(a, v, DT)
    assert np.all(err < tol), f'worst {err.max():.3g} N'
    assert tol.max() < 0.1
