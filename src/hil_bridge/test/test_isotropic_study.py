"""Short form of the isotropic force study: identification and one metric run on the simulated rig.

Lee et al. 2004: identification (eqs 9-11) recovers the simulator's Lambda(q) + m_h and k_h, and
the MIMO loop tracks force isotropically to a higher frequency than the per-axis SISO loops.
"""

import dataclasses

import numpy as np
import pytest

from haptic_controllers.identification import isotropic_bandwidth, isotropic_error
from haptic_controllers.impedance import ImpedanceParams
from haptic_controllers.isotropic import (
    ImpedanceModel,
    ModelSchedule,
    ScalarCompensator,
    save_models,
)
from hil_bridge.workbench.isotropic_study import (
    FILTERS,
    LOWPASS_HZ,
    StudyConfig,
    _lags,
    design_gain,
    identify_pose,
    metric_run,
    predicted,
)

# Coulomb friction off (the identification targets); the default hand (b_h = 10 N s/m, its
# resonance at 2.8 Hz lightly damped, where the per-axis loops lose the force).
DEVICE = {'coulomb_friction': (0.0, 0.0)}
POSE = (0.0, 1.5707963267948966)


@pytest.fixture(scope='module')
def ident():
    # 2 s periods (lines from 0.5 Hz: the y mode, k_h with 7.8 kg, is at 1 Hz and K needs lines
    # below it), 6 periods, 4 of them discarded (that mode decays slowly in open loop).
    cfg = dataclasses.replace(StudyConfig(), periods=6, skip=4)
    return identify_pose(POSE, cfg, filter_order=2, device=DEVICE)


def test_identification_recovers_the_simulator(ident):
    truth = ident['truth']
    est, true = ident['total'], truth['total']
    assert ident['saturated_samples'] == 0
    assert est.method == 'as fitted' and np.all(est.roots.real < 0)
    # Targets of the study: mass and stiffness within 3 % (diagonal; off-diagonal within 3 % of
    # the diagonal), damping diagonal within 15 %.
    for name, tol in (('M', 0.03), ('K', 0.03)):
        e, t = getattr(est, name), getattr(true, name)
        scale = np.sqrt(np.outer(np.diag(t), np.diag(t)))
        assert np.all(np.abs(e - t) <= tol * scale), (name, e, t)
    np.testing.assert_allclose(np.diag(est.B), np.diag(true.B), rtol=0.15)
    hand, th = ident['hand'], truth['hand']
    np.testing.assert_allclose(np.diag(hand.M), np.diag(th.M), rtol=0.03)
    np.testing.assert_allclose(np.diag(hand.K), np.diag(th.K), rtol=0.03)
    # The hand damping: the device reports the interaction force at the sample instant (the
    # acceleration of the mean over the last substep, half a sample late, made it +41 %). What is
    # left (+8 % here) is aliasing of the sampled force: the held torque's images at f +- 1 kHz
    # fold back, and the inertial term m_h a carries them (w^2 times the motion's). The study's
    # target: damping diagonal within 15 %.
    np.testing.assert_allclose(np.diag(hand.B), np.diag(th.B), rtol=0.15)


def test_mimo_metric_beats_siso(ident, tmp_path):
    cfg = StudyConfig.short()
    hand = ImpedanceModel(ident['hand'].M, ident['hand'].B, ident['hand'].K)
    total = ImpedanceModel(ident['total'].M, ident['total'].B, ident['total'].K)
    path = save_models(tmp_path / 'models.yaml', ModelSchedule([POSE], [total], hand), 1000.0)
    common = dict(sample_rate=1000.0, force_loop_lag_zero_hz=14.0, force_loop_lag_pole_hz=2.0,
                  force_loop_lowpass_hz=150.0, force_loop_lowpass_order=1)
    mimo = metric_run(POSE, ImpedanceParams(variant='isotropic_force', force_loop_gain=7.0,
                                            isotropic_model_file=str(path), **common),
                      cfg, filter_order=2, device=DEVICE)
    siso = metric_run(POSE, ImpedanceParams(variant='siso_force',
                                            siso_gains=np.array([10.0, 43.0]), **common),
                      cfg, filter_order=2, device=DEVICE)
    assert mimo['saturated_samples'] == 0 and siso['saturated_samples'] == 0
    assert mimo['bw_meas'] is not None and mimo['bw_meas'] >= 3.0
    assert siso['bw_meas'] is None or siso['bw_meas'] < mimo['bw_meas']
    # The true interaction force tracks at least as far as the measured (filtered) one.
    assert mimo['bw_true'] >= mimo['bw_meas']


@pytest.mark.parametrize('notches', [(), ((45.0, 1.0, 0.5),)])
def test_design_with_a_notch_stage_predicts_with_it(ident, notches):
    """design_gain's notch stages are in the compensator its prediction uses: its predicted
    bandwidth is that of ``T = (I + L)^-1 L`` with ``g`` built independently with the notch, at
    the gain it chose (50 Hz filter)."""
    cfg = StudyConfig()
    hand = ImpedanceModel(ident['hand'].M, ident['hand'].B, ident['hand'].K)
    total = ImpedanceModel(ident['total'].M, ident['total'].B, ident['total'].K)
    fo, fc = FILTERS['filter50']
    f_dense = np.geomspace(0.1, 490.0, 300)
    f_metric = np.asarray(cfg.metric_bins) * cfg.sample_rate / cfg.period_samples
    lags_d, lags_m = _lags(cfg, f_dense, fo, {}, fc), _lags(cfg, f_metric, fo, {}, fc)
    d = design_gain('isotropic_force', hand, [total], cfg.sample_rate, lags_d, f_dense,
                    f_metric, lags_m, notches=notches, stages=((40.0, 2.0),))
    assert d.get('notches', []) == [list(n) for n in notches]
    g = ScalarCompensator(d['gain'][0], 40.0, 2.0, [LOWPASS_HZ], cfg.sample_rate,
                          notches=notches)
    G = g.response(f_metric)[:, None, None] * (total.response(f_metric)
                                               @ np.linalg.inv(hand.response(f_metric)))
    P = hand.response(f_metric) @ np.linalg.inv(total.response(f_metric))
    T = predicted('isotropic_force', G, P, lags_m)['T_meas']
    bw = isotropic_bandwidth(f_metric, isotropic_error(T)[:, 0])
    assert d['predicted_bandwidth_hz'] == [pytest.approx(bw, rel=1e-12)]
