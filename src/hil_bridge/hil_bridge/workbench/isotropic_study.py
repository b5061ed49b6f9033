"""Isotropic force control study (Lee et al. 2004) on the simulated rig: identify, design, measure.

``haptic_experiment isotropic [--short] [--out DIR]`` runs, in lockstep and without ROS (the
device simulator, the force sensor's chain and the impedance controller's core stepped in the
graph's order: sample ``k`` is read, the controller's torque of stamp ``k`` is held over
``[t_k, t_k+1)``):

1. **Identification** at three or more poses, VE off: two multisine experiments (eq 9, directions
   ``[[1, 1], [1, -1]]``) on the commanded Cartesian force ``F_cmd`` (``tau = J^T F_cmd``); FFT
   of whole periods of ``F_cmd``, the measured force and the tool displacement (forward
   kinematics of the resolver angles); ``Z_H = F_meas X^-1`` and ``Z_T = F_cmd X^-1`` (eq 10,
   this project's sign convention) after dividing out the known lags (torque loop and hold on
   ``F_cmd``, the force filter on ``F_meas``); weighted LS of ``M s^2 + B s + K`` (eq 11);
   positizing (section 5.1). Compared with the simulator's truth: ``Lambda(q) + m_h``,
   ``J^-T B_joint J^-1 + b_h``, ``k_h`` and ``m_h, b_h, k_h``.
2. **Design** from the identified models only: the scalar compensator's shape (lag zero) and gain
   are chosen by one rule for every law: the largest predicted isotropic bandwidth with the
   predicted sensitivity peak ``max_w sigma_max((I + L)^-1) <= MS_MAX`` (about 6 dB gain and 29
   degrees phase margin). The SISO baseline gets a gain per axis from its own diagonal loop.
3. **Metric** (section 3.1): closed-loop runs with the desired force a multisine injected as
   ``F_e`` (two runs, directions as above), ``T = F(jw) F_d(jw)^-1`` on the measured force and
   on the true interaction force of the device's ground truth, ``sigma_max(T - I)`` and the
   isotropic bandwidth, for open loop, ``force_feedback``, ``siso_force`` and
   ``isotropic_force``, at the identified poses and between them (gain scheduling), with and
   without the 20 Hz force filter, with Coulomb friction on and off, and with the grip released.

Outputs in the folder: ``models.yaml`` (the file ``isotropic_model_file`` loads),
``metrics.json``, ``report.md`` and the plots.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haptic_common.filters import ButterworthLowPass
from haptic_controllers.identification import (
    DEFAULT_DIRECTIONS,
    ISOTROPIC_THRESHOLD,
    divide_lags,
    fit_second_order,
    frf_matrix,
    isotropic_bandwidth,
    isotropic_error,
    known_lags,
    make_physical,
    multisine,
    spectra,
)
from haptic_controllers.impedance import ImpedanceController, ImpedanceInputs, ImpedanceParams
from haptic_controllers.isotropic import (
    ImpedanceModel,
    ModelSchedule,
    ScalarCompensator,
    save_models,
)
from haptic_device_sim.arm import ArmModel
from haptic_device_sim.device import DeviceConfig, DeviceSimulator
from hil_bridge.calibration import THESIS_GAIN_V_PER_N, THESIS_ZERO_LOAD_V, Calibration

__all__ = [
    'StudyConfig',
    'SimRig',
    'identify_pose',
    'identification_runs',
    'identify_records',
    'design_gain',
    'metric_run',
    'metric_runs',
    'metric_records',
    'run_study',
    'main',
]

# Poses [theta1, theta2] of the identification [rad] (theta2 spans the arm's anisotropy).
IDENT_POSES = ((0.3, 1.1), (0.0, 1.5707963267948966), (-0.4, 2.1))
# Poses between them for the gain schedule [rad].
BETWEEN_POSES = ((0.15, 1.33), (-0.2, 1.84))
# Largest predicted sensitivity peak of a design [-] (6 dB gain margin, 29 degrees phase margin).
MS_MAX = 2.0
# Lag stages (zero, pole) tried by the design [Hz], and the roll-off corner [Hz].
LAG_STAGES_HZ = tuple((z, p) for z in (3.0, 5.0, 7.0, 10.0, 14.0, 20.0, 30.0, 40.0)
                      for p in (0.25, 0.5, 1.0, 2.0) if p < z)
LOWPASS_HZ = 150.0
# Weight corner of eq 11 (Lee et al. 2004 use 7 Hz) [Hz].
WEIGHT_CORNER_HZ = 7.0


@dataclass
class StudyConfig:
    """Parameters of the study (the short form of the test suite shrinks them).

    Attributes:
        sample_rate: [Hz].
        period_samples: samples per multisine period (0.5 Hz resolution at 2000 / 1 kHz).
        periods: periods per experiment, the first ``skip`` discarded.
        skip: transient periods discarded.
        ident_bins, metric_bins: excited DFT bins, odd ones only (an odd multisine): the
            arm's quadratic nonlinearities (centrifugal and Coriolis forces, the Jacobian
            changing with the motion) put their products of two lines on even bins, where they
            do not bias the FRF (with every bin excited, K_T along y came out 15 % high).
        ident_force_n: amplitude per frequency of the identification, at low frequency [N];
            grows as ``sqrt(1 + (f / 4 Hz)^2)`` to keep the high-frequency motion measurable.
        metric_force_n: amplitude per frequency of the desired force [N].
        poses, between: identification poses and poses between them [rad].
        device: DeviceConfig overrides for every run.
    """

    sample_rate: float = 1000.0
    period_samples: int = 2000
    periods: int = 8
    skip: int = 4
    ident_bins: tuple[int, ...] = tuple(range(1, 60, 2))
    metric_bins: tuple[int, ...] = tuple(range(1, 60, 2))
    ident_force_n: float = 0.6
    metric_force_n: float = 0.4
    poses: tuple[tuple[float, float], ...] = IDENT_POSES
    between: tuple[tuple[float, float], ...] = BETWEEN_POSES
    device: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def short(cls) -> StudyConfig:
        """A short form: 1 s periods, 4 periods (2 discarded), fewer lines."""
        return cls(period_samples=1000, periods=4, skip=2, ident_bins=tuple(range(1, 30, 2)),
                   metric_bins=tuple(range(1, 30, 2)))


class SimRig:
    """Device simulator + the force sensor's chain + the resolvers' forward kinematics.

    The force sensor's chain is that of the force_sensor node: per channel
    ``F = (v - offset) / gain`` (tool frame), Butterworth low-pass (order 0 = off), rotation to
    base_link by ``theta1 + theta2`` of the measured joint angles.
    """

    def __init__(self, q0, sample_rate: float, filter_order: int = 2, cutoff_hz: float = 20.0,
                 **device) -> None:
        cfg = DeviceConfig(initial_position=tuple(float(v) for v in q0), **device)
        self.sim = DeviceSimulator(cfg)
        self.dt = 1.0 / sample_rate
        self.cal = Calibration(THESIS_GAIN_V_PER_N, THESIS_ZERO_LOAD_V)
        self.filter = ButterworthLowPass(filter_order, cutoff_hz, sample_rate, n_channels=2)
        self.filter_order, self.cutoff_hz = int(filter_order), float(cutoff_hz)
        self.arm = self.sim.arm
        self.sample = self.sim.sample
        f = self.cal.force(self.sample.volts)
        self.filter.reset(f)
        self.limits = np.asarray(self.sim.motor.torque_limits, dtype=float)

    def measured_force(self) -> np.ndarray:
        """``/force_sensor/wrench`` of the newest sample [N], base_link."""
        s = self.sample
        f = self.filter.update(self.cal.force(s.volts))
        phi = float(s.position[0] + s.position[1])
        c, si = math.cos(phi), math.sin(phi)
        return np.array([c * f[0] - si * f[1], si * f[0] + c * f[1]])

    def step(self, tau: np.ndarray) -> None:
        """Hold ``tau`` (clipped to the motor limits, as torque_guard does) over one sample."""
        self.sample = self.sim.update(np.clip(tau, -self.limits, self.limits), self.dt)


def _run(rig: SimRig, n: int, command) -> dict[str, np.ndarray]:
    """Run ``n`` samples; ``command(k, q, dq, f_meas) -> (tau, f_cmd)``."""
    keys = ('x', 'x_true', 'f_meas', 'f_true', 'f_cmd', 'tau')
    out = {k: np.zeros((n, 2)) for k in keys}
    sat = 0
    for k in range(n):
        s = rig.sample
        f_meas = rig.measured_force()
        q, dq = s.position, s.velocity
        tau, f_cmd = command(k, q, dq, f_meas)
        sat += int(np.any(np.abs(tau) > rig.limits))
        out['x'][k] = rig.arm.forward_kinematics(q)
        out['x_true'][k] = s.tool_position
        out['f_meas'][k] = f_meas
        out['f_true'][k] = s.interaction_force
        out['f_cmd'][k] = f_cmd
        out['tau'][k] = tau
        rig.step(tau)
    out['saturated'] = np.array(sat)
    return out


def _lags(cfg: StudyConfig, freqs: np.ndarray, filter_order: int, device: dict,
          cutoff_hz: float = 20.0) -> dict:
    bw = np.asarray(device.get('motor_bandwidth_hz', DeviceConfig.motor_bandwidth_hz), float)
    return known_lags(freqs, cfg.sample_rate, motor_bandwidth_hz=float(np.mean(bw)), hold=True,
                      filter_order=filter_order, filter_cutoff_hz=cutoff_hz,
                      delay_samples=int(device.get('command_delay_steps',
                                                   DeviceConfig.command_delay_steps)))


def true_models(q, device: dict) -> dict[str, ImpedanceModel]:
    """The simulator's true ``Z_H`` and ``Z_T`` at ``q`` (linearised: viscous friction only)."""
    c = dataclasses.replace(DeviceConfig(), **{k: v for k, v in device.items()
                                                if k in {f.name for f in
                                                         dataclasses.fields(DeviceConfig)}})
    arm = ArmModel()
    q = np.asarray(q, dtype=float)
    jinv = np.linalg.inv(arm.jacobian(q))
    lam = arm.cartesian_inertia(q)
    b_tool = jinv.T @ np.diag(np.asarray(c.viscous_friction, float)) @ jinv
    eye = np.eye(2)
    hand = ImpedanceModel(c.m_h * eye, c.b_h * eye, c.k_h * eye)
    total = ImpedanceModel(lam + c.m_h * eye, b_tool + c.b_h * eye, c.k_h * eye)
    return {'hand': hand, 'total': total, 'coulomb_tool_n': (np.abs(jinv.T) @ np.asarray(
        c.coulomb_friction, float)).tolist()}


def identify_pose(q, cfg: StudyConfig, filter_order: int = 2, device: dict | None = None,
                  seed: int = 1) -> dict[str, Any]:
    """Identification at pose ``q`` (module docstring, step 1)."""
    recs = identification_runs(q, cfg, filter_order, device, seed)
    return identify_records(q, recs, cfg, filter_order, device)


def identification_runs(q, cfg: StudyConfig, filter_order: int = 2, device: dict | None = None,
                        seed: int = 1, experiments: tuple[int, ...] = (0, 1)) -> list[dict]:
    """The open-loop multisine experiments of :func:`identify_pose`, one record each."""
    device = {**cfg.device, **(device or {})}
    freqs_bins = np.asarray(cfg.ident_bins)
    f_hz = freqs_bins * cfg.sample_rate / cfg.period_samples
    amp = cfg.ident_force_n * np.sqrt(1.0 + (f_hz / 4.0) ** 2)
    ms = multisine(freqs_bins, cfg.period_samples, cfg.sample_rate, amp, seed=seed)
    u = ms.signals(DEFAULT_DIRECTIONS, cfg.periods)
    recs = []
    for c in experiments:
        rig = SimRig(q, cfg.sample_rate, filter_order, **device)
        uc = u[c]

        def command(k, qm, dq, f_meas, uc=uc, rig=rig):
            return rig.arm.jacobian(qm).T @ uc[k], uc[k]

        recs.append(_run(rig, u.shape[1], command))
    return recs


def identify_records(q, recs: list[dict[str, np.ndarray]], cfg: StudyConfig,
                     filter_order: int = 2, device: dict | None = None) -> dict[str, Any]:
    """Identification from two recorded experiments (module docstring, step 1).

    Each record holds, per sample from the first of the multisine: ``f_cmd`` (the commanded
    force), ``f_meas`` (the force sensor's), ``x`` (forward kinematics of the resolver angles)
    and ``saturated`` (samples beyond the torque limits). The ROS-free runs of
    :func:`identify_pose` and the bags of the graph route
    (:mod:`hil_bridge.workbench.isotropic_graph`) both end here.
    """
    device = {**cfg.device, **(device or {})}
    freqs_bins = np.asarray(cfg.ident_bins)
    f_hz = freqs_bins * cfg.sample_rate / cfg.period_samples
    F_cmd, F_meas, X = [], [], []
    sat = 0
    for rec in recs:
        sat += int(rec['saturated'])
        x = rec['x'] - rec['x'][: cfg.period_samples].mean(axis=0)
        F_cmd.append(spectra(rec['f_cmd'], cfg.period_samples, freqs_bins, cfg.skip))
        F_meas.append(spectra(rec['f_meas'], cfg.period_samples, freqs_bins, cfg.skip))
        X.append(spectra(x, cfg.period_samples, freqs_bins, cfg.skip))
    F_cmd, F_meas, X = (np.stack(v, axis=2) for v in (F_cmd, F_meas, X))
    lags = _lags(cfg, f_hz, filter_order, device)
    Z_H = frf_matrix(divide_lags(F_meas, lags['sensor']), X)
    Z_T = frf_matrix(divide_lags(F_cmd, 1.0 / lags['actuation']), X)
    a = 2 * math.pi * WEIGHT_CORNER_HZ
    fit_h, fit_t = fit_second_order(f_hz, Z_H, a), fit_second_order(f_hz, Z_T, a)
    phys_h = make_physical(fit_h.M, fit_h.B, fit_h.K)
    phys_t = make_physical(fit_t.M, fit_t.B, fit_t.K)
    truth = true_models(q, device)
    return {'q': list(map(float, q)), 'frequencies_hz': f_hz, 'Z_H': Z_H, 'Z_T': Z_T,
            'fit_hand': fit_h, 'fit_total': fit_t, 'hand': phys_h, 'total': phys_t,
            'truth': truth, 'saturated_samples': sat}


def _errors(est, true: ImpedanceModel) -> dict[str, Any]:
    """Element errors: diagonal relative [%], off-diagonal relative to the diagonal [%]."""
    out = {}
    for name in 'MBK':
        e, t = np.asarray(getattr(est, name)), getattr(true, name)
        diag = np.abs(np.diag(t))
        rel = np.abs(e - t) / np.sqrt(np.outer(diag, diag))
        out[name] = float(np.max(rel) * 100.0)
        out[name + '_diag'] = (100.0 * np.abs(np.diag(e) - np.diag(t)) / diag).tolist()
    return out


# --- design ---------------------------------------------

def _plant(hand: ImpedanceModel, total: ImpedanceModel, f: np.ndarray) -> np.ndarray:
    return hand.response(f) @ np.linalg.inv(total.response(f))


def predicted(law: str, G: np.ndarray, P: np.ndarray, lags: dict) -> dict[str, np.ndarray]:
    """Predicted loop, sensitivity and tracking: ``L = H_s P H_a G``, ``T_meas = (I+L)^-1 L``."""
    eye = np.eye(2)
    act, sens = lags['actuation'][:, None, None], lags['sensor'][:, None, None]
    PG = P @ (act * G)
    L = sens * PG
    S = np.linalg.inv(eye + L)
    if law == 'force_feedback':  # F_cmd = F_e + K_F e: T = (I + L)^-1 H_s P H_a (I + K_F)
        k = G[0, 0, 0].real
        direct = P * act * (1 + k)
        return {'S': S, 'T_meas': S @ (sens * direct), 'T_true': S @ direct}
    if law == 'open_loop':
        direct = P * act
        return {'S': np.broadcast_to(eye, P.shape), 'T_meas': sens * direct, 'T_true': direct}
    return {'S': S, 'T_meas': S @ L, 'T_true': S @ PG}


def design_gain(law: str, hand: ImpedanceModel, totals: list[ImpedanceModel],
                sample_rate: float, lags_dense: dict, f_dense: np.ndarray, f_metric: np.ndarray,
                lags_metric: dict, notches: tuple = (),
                stages: tuple | None = None, sections: tuple = (),
                lowpass_hz: float = LOWPASS_HZ, mt_max: float | None = None) -> dict[str, Any]:
    """Choose the lag stage and gain(s) of ``law`` for all poses at once (module docstring).

    A candidate must keep the predicted sensitivity peak at or below :data:`MS_MAX` at every
    identified pose; among those, the one with the largest smallest-over-the-poses predicted
    isotropic bandwidth wins. The SISO baseline's per-axis gains come from each axis' own scalar
    loop ``H_s P_ii H_a K_i g0`` (smallest over the poses), then scaled together, upwards from
    2 % of them, as far as the coupled loops meet the same bound. Every scan of a gain goes
    upwards and stops at the first violation: past it, a small peak can hide an encirclement.
    ``notches``: notch stages ``(f [Hz], Q, depth)`` of ``g`` in every candidate (none by
    default); ``stages``: the lag stages tried (default :data:`LAG_STAGES_HZ`); ``sections``:
    second-order stages ``(zero [Hz], zero damping, pole [Hz], pole damping)`` of ``g`` (none by
    default); ``lowpass_hz``: the low-pass corner (default :data:`LOWPASS_HZ`); ``mt_max``:
    also bound the predicted true force's tracking peak ``max sigma_max(T_true)`` (none by
    default).
    """
    eye = np.eye(2)
    P = [_plant(hand, t, f_dense) for t in totals]
    Pm = [_plant(hand, t, f_metric) for t in totals]
    gains = np.geomspace(0.05, 500.0, 90)
    best: dict[str, Any] = {'bandwidth_hz': -1.0, 'per_pose': []}

    def ok(Gs):
        for Pk, G in zip(P, Gs, strict=True):
            pr = predicted('mimo', G, Pk, lags_dense)
            if float(np.max(np.linalg.svd(pr['S'], compute_uv=False)[:, 0])) > MS_MAX:
                return False
            if mt_max is not None and float(np.max(np.linalg.svd(
                    pr['T_true'], compute_uv=False)[:, 0])) > mt_max:
                return False
        return True

    if law not in ('isotropic_force', 'siso_force'):
        stages = ((0.0, 0.0),)
    elif stages is None:
        stages = LAG_STAGES_HZ
    for fz, fp in stages:
        if law == 'force_feedback':
            shape = np.ones(len(f_dense), complex)
            shape_m = np.ones(len(f_metric), complex)
        else:
            g0 = ScalarCompensator(1.0, fz, fp, [lowpass_hz], sample_rate, notches=notches,
                                   sections=sections)
            shape, shape_m = g0.response(f_dense), g0.response(f_metric)
        if law == 'isotropic_force':
            inv = [t.response(f_dense) @ np.linalg.inv(hand.response(f_dense)) for t in totals]
            inv_m = [t.response(f_metric) @ np.linalg.inv(hand.response(f_metric))
                     for t in totals]

            def make(k, inv=inv, inv_m=inv_m, shape=shape, shape_m=shape_m):
                return ([k * shape[:, None, None] * v for v in inv],
                        [k * shape_m[:, None, None] * v for v in inv_m])
            cands = list(gains)
        elif law == 'siso_force':
            k_axis = []
            for i in range(2):
                ks = []
                for Pk in P:
                    Li = lags_dense['sensor'] * lags_dense['actuation'] * Pk[:, i, i] * shape
                    # Ascending, up to the first violation: past it a small peak can hide an
                    # encirclement of -1 (unstable).
                    k_ok = gains[0]
                    for k in gains:
                        if np.max(np.abs(1 / (1 + k * Li))) > MS_MAX:
                            break
                        k_ok = k
                    ks.append(k_ok)
                k_axis.append(min(ks))
            k_axis = np.array(k_axis)

            def make(k, shape=shape, shape_m=shape_m):
                d = np.diag(k)[None]
                return ([shape[:, None, None] * d] * len(P),
                        [shape_m[:, None, None] * d] * len(P))
            cands = [sc * k_axis for sc in np.geomspace(0.02, 1.0, 60)]
        else:  # force_feedback: K_F
            def make(k):
                return ([k * np.broadcast_to(eye, (len(f_dense), 2, 2))] * len(P),
                        [k * np.broadcast_to(eye, (len(f_metric), 2, 2))] * len(P))
            cands = list(gains)
        for k in cands:
            Gs, Gms = make(k)
            if not ok(Gs):
                break
            bws = []
            for Pk, Gm in zip(Pm, Gms, strict=True):
                T = predicted(law, Gm, Pk, lags_metric)['T_meas']
                bw = isotropic_bandwidth(f_metric, isotropic_error(T)[:, 0])
                bws.append(-0.5 if bw is None else bw)
            if min(bws) > best['bandwidth_hz']:
                best = {'bandwidth_hz': min(bws), 'per_pose': bws,
                        'gain': np.atleast_1d(k).tolist(), 'lag_zero_hz': fz, 'lag_pole_hz': fp}
                if notches:
                    best['notches'] = [list(n) for n in notches]
                if sections:
                    best['sections'] = [list(c) for c in sections]
                if lowpass_hz != LOWPASS_HZ:
                    best['lowpass_hz'] = lowpass_hz
    best['predicted_bandwidth_hz'] = best.pop('per_pose')
    best.pop('bandwidth_hz')
    return best


# --- metric runs ---------------------------------------------

def _params(law: str, design: dict, sample_rate: float, model_file: Path) -> ImpedanceParams:
    p = ImpedanceParams(variant=law if law != 'open_loop' else 'open_loop',
                        sample_rate=sample_rate)
    if law == 'force_feedback':
        p = p.replace(K_F=float(design['gain'][0]))
    elif law in ('isotropic_force', 'siso_force'):
        p = p.replace(force_loop_lag_zero_hz=design['lag_zero_hz'],
                      force_loop_lag_pole_hz=design['lag_pole_hz'],
                      force_loop_lowpass_hz=design.get('lowpass_hz', LOWPASS_HZ),
                      force_loop_lowpass_order=1, isotropic_model_file=str(model_file),
                      force_loop_sections=[v for c in design.get('sections', ()) for v in c],
                      force_loop_notch_hz=[n[0] for n in design.get('notches', ())],
                      force_loop_notch_q=[n[1] for n in design.get('notches', ())],
                      force_loop_notch_depth=[n[2] for n in design.get('notches', ())])
        if law == 'isotropic_force':
            p = p.replace(force_loop_gain=float(design['gain'][0]))
        else:
            p = p.replace(siso_gains=np.asarray(design['gain'], dtype=float))
    return p


def metric_run(q, params: ImpedanceParams, cfg: StudyConfig, filter_order: int = 2,
               device: dict | None = None, seed: int = 2, cutoff_hz: float = 20.0,
               grip_switch: bool = False) -> dict[str, Any]:
    """``T(jw)`` on the measured and the true force at pose ``q`` under ``params``.

    ``grip_switch``: the controller is told the grip (the device's, as a handle switch would
    report it); without it the controller assumes a gripping hand.
    """
    recs = metric_runs(q, params, cfg, filter_order, device, seed, cutoff_hz, grip_switch)
    return metric_records(recs, cfg)


def metric_runs(q, params: ImpedanceParams, cfg: StudyConfig, filter_order: int = 2,
                device: dict | None = None, seed: int = 2, cutoff_hz: float = 20.0,
                grip_switch: bool = False, experiments: tuple[int, ...] = (0, 1)
                ) -> list[dict]:
    """The closed-loop multisine runs of :func:`metric_run`, one record each."""
    device = {**cfg.device, **(device or {})}
    bins = np.asarray(cfg.metric_bins)
    ms = multisine(bins, cfg.period_samples, cfg.sample_rate, cfg.metric_force_n, seed=seed)
    u = ms.signals(DEFAULT_DIRECTIONS, cfg.periods)
    recs = []
    for c in experiments:
        rig = SimRig(q, cfg.sample_rate, filter_order, cutoff_hz, **device)
        ctrl = ImpedanceController(params, arm=rig.arm)
        uc = u[c]

        def command(k, qm, dq, f_meas, uc=uc, ctrl=ctrl, rig=rig):
            grip = bool(rig.sample.grip) if grip_switch else True
            out = ctrl.update(ImpedanceInputs(q=qm, dq=dq, f_env=uc[k], f_meas=f_meas,
                                              grip=grip))
            return out.torque, out.force_command

        rec = _run(rig, u.shape[1], command)
        rec['f_d'] = uc
        recs.append(rec)
    return recs


def metric_records(recs: list[dict[str, np.ndarray]], cfg: StudyConfig) -> dict[str, Any]:
    """``T(jw)`` and the isotropic bandwidth from two closed-loop records (section 3.1).

    Each record holds, per sample from the first of the multisine: ``f_d`` (the desired force),
    ``f_meas``, ``f_true`` (the device's interaction force), ``f_cmd``, ``tau`` (the torque the
    controller computed), ``x_true`` and ``saturated``. Shared by :func:`metric_run` and the
    graph route.
    """
    bins = np.asarray(cfg.metric_bins)
    f_hz = bins * cfg.sample_rate / cfg.period_samples
    D, Fm, Ft = [], [], []
    sat, peak_tau, peak_cmd, excursion = 0, np.zeros(2), 0.0, 0.0
    for rec in recs:
        sat += int(rec['saturated'])
        peak_tau = np.maximum(peak_tau, np.max(np.abs(rec['tau']), axis=0))
        peak_cmd = max(peak_cmd, float(np.max(np.linalg.norm(rec['f_cmd'], axis=1))))
        excursion = max(excursion, float(np.max(np.linalg.norm(
            rec['x_true'] - rec['x_true'][0], axis=1))))
        D.append(spectra(rec['f_d'], cfg.period_samples, bins, cfg.skip))
        Fm.append(spectra(rec['f_meas'], cfg.period_samples, bins, cfg.skip))
        Ft.append(spectra(rec['f_true'], cfg.period_samples, bins, cfg.skip))
    D, Fm, Ft = (np.stack(v, axis=2) for v in (D, Fm, Ft))
    T_meas, T_true = frf_matrix(Fm, D), frf_matrix(Ft, D)
    s_meas, s_true = isotropic_error(T_meas), isotropic_error(T_true)
    finite = bool(np.all(np.isfinite(s_meas)))
    return {'frequencies_hz': f_hz, 'sigma_meas': s_meas, 'sigma_true': s_true,
            'T_meas': T_meas, 'T_true': T_true,
            'bw_meas': isotropic_bandwidth(f_hz, s_meas[:, 0]) if finite else None,
            'bw_true': isotropic_bandwidth(f_hz, s_true[:, 0]) if finite else None,
            'saturated_samples': sat, 'torque_peak': peak_tau.tolist(),
            'force_command_peak_n': peak_cmd, 'excursion_m': excursion}


# --- the study ---------------------------------------------

LAWS = ('open_loop', 'force_feedback', 'siso_force', 'isotropic_force')
# Force filters of the metric conditions: name -> (Butterworth order, 0 = off; cut-off [Hz]).
FILTERS = {'filter20': (2, 20.0), 'filter50': (2, 50.0), 'nofilter': (0, 20.0)}
# Without the filter the loops track beyond the 29.5 Hz of the default lines: the metric then
# excites odd bins up to 99.5 Hz, with 0.22 N per line (the same rms force as 30 lines of 0.4 N).
WIDE_BINS = tuple(range(1, 200, 2))
WIDE_FORCE_N = 0.22


# Metric conditions: name -> (force filter of FILTERS, device overrides, poses: 'ident' the
# identified ones, 'all' with the poses between them).
CONDITIONS = {
    # name: (force filter, device overrides, poses)
    'filter20_coulomb': ('filter20', {}, 'all'),
    'filter50_coulomb': ('filter50', {}, 'all'),
    'nofilter_coulomb': ('nofilter', {}, 'ident'),
    'filter20_nocoulomb': ('filter20', {'coulomb_friction': (0.0, 0.0)}, 'ident'),
}


def _filter_config(cfg: StudyConfig, name: str) -> StudyConfig:
    """The study's configuration for the metric runs under the force filter ``name``."""
    if name != 'nofilter':
        return cfg
    top = cfg.period_samples // 2
    bins = tuple(b for b in WIDE_BINS if b < top) if cfg.metric_bins == StudyConfig.metric_bins \
        else tuple(b for b in range(1, 4 * max(cfg.metric_bins), 2) if b < top)
    return dataclasses.replace(cfg, metric_bins=bins, metric_force_n=WIDE_FORCE_N)


def _fmt_bw(v) -> str:
    return 'none' if v is None else f'{v:.2f}'


def run_study(out: Path, cfg: StudyConfig | None = None, plots: bool = True,
              conditions: tuple[str, ...] | None = None, log=print) -> dict[str, Any]:
    """Identification, design and metric (module docstring); writes the folder ``out``."""
    cfg = cfg or StudyConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    summary: dict[str, Any] = {'config': dataclasses.asdict(cfg), 'identification': {},
                               'design': {}, 'metric': []}
    all_conditions = CONDITIONS
    conditions = conditions or tuple(all_conditions)
    unknown = [c for c in conditions if c not in all_conditions]
    if unknown:
        raise ValueError(f'unknown metric condition(s) {unknown}; allowed: {list(all_conditions)}')
    schedules: dict[int, ModelSchedule] = {}
    idents: dict[str, list] = {}
    # Identification: filter on and off (its lag divided out), Coulomb friction on and off.
    for fo, dev, tag in ((2, {'coulomb_friction': (0.0, 0.0)}, 'nocoulomb'), (2, {}, 'coulomb')):
        rows = []
        for q in cfg.poses:
            r = identify_pose(q, cfg, filter_order=fo, device=dev)
            rows.append(r)
            e_t, e_h = _errors(r['total'], r['truth']['total']), _errors(r['hand'],
                                                                        r['truth']['hand'])
            log(f'identify {tag:9s} q={np.round(q, 3).tolist()}: Z_T err M {e_t["M"]:.2f} % '
                f'B {e_t["B"]:.1f} % K {e_t["K"]:.2f} %, Z_H err M {e_h["M"]:.2f} % B '
                f'{e_h["B"]:.1f} % K {e_h["K"]:.2f} % ({r["total"].method}/{r["hand"].method})')
        idents[tag] = rows
        summary['identification'][tag] = [_ident_summary(r) for r in rows]
    # Models file: the ones identified with Coulomb friction on (as a rig would see it).
    rows = idents['coulomb']
    hand = ImpedanceModel(np.mean([r['hand'].M for r in rows], axis=0),
                          np.mean([r['hand'].B for r in rows], axis=0),
                          np.mean([r['hand'].K for r in rows], axis=0))
    totals = [ImpedanceModel(r['total'].M, r['total'].B, r['total'].K) for r in rows]
    schedule = ModelSchedule([r['q'] for r in rows], totals, hand)
    schedules[0] = schedule
    model_file = save_models(out / 'models.yaml', schedule, cfg.sample_rate,
                             extra={'weight_corner_hz': WEIGHT_CORNER_HZ,
                                    'source': 'haptic_experiment isotropic'})
    f_dense = np.geomspace(0.1, 0.49 * cfg.sample_rate, 600)
    final: dict[tuple, dict] = {}
    totals_id = [schedule.total_at(q) for q in cfg.poses]
    filters = {name: FILTERS[name] for name in dict.fromkeys(
        all_conditions[c][0] for c in conditions)}
    filters.setdefault('filter20', FILTERS['filter20'])  # the grip-released runs
    cfgs = {name: _filter_config(cfg, name) for name in filters}
    for name, (fo, fc) in filters.items():
        cf = cfgs[name]
        f_metric = np.asarray(cf.metric_bins) * cf.sample_rate / cf.period_samples
        lags_d = _lags(cf, f_dense, fo, cf.device, fc)
        lags_m = _lags(cf, f_metric, fo, cf.device, fc)
        for law in LAWS[1:]:
            final[(name, law)] = design_gain(law, hand, totals_id, cf.sample_rate, lags_d,
                                             f_dense, f_metric, lags_m)
            summary['design'][f'{name}_{law}'] = final[(name, law)]
            log(f'design {name} {law}: {final[(name, law)]}')
        final[(name, 'open_loop')] = {}
    runs = []
    pose_sets = {'ident': list(cfg.poses), 'all': list(cfg.poses) + list(cfg.between)}
    for cond in conditions:
        name, dev, which = all_conditions[cond]
        fo, fc = FILTERS[name]
        for q in pose_sets[which]:
            kind = 'identified' if tuple(q) in [tuple(p) for p in cfg.poses] else 'between'
            for law in LAWS:
                params = _params(law, final[(name, law)], cfg.sample_rate, model_file)
                r = metric_run(q, params, cfgs[name], filter_order=fo, device=dev,
                               cutoff_hz=fc)
                r.update({'condition': cond, 'q': list(q), 'pose_kind': kind, 'law': law})
                runs.append(r)
                log(f'metric {cond:19s} q={list(q)} {law:16s} bw meas {_fmt_bw(r["bw_meas"])} '
                    f'true {_fmt_bw(r["bw_true"])} Hz, saturated {r["saturated_samples"]}, '
                    f'torque peak {np.round(r["torque_peak"], 2).tolist()}')
    # Grip released: the force loops with no hand (centre pose, filter on, Coulomb on), without
    # and with the grip switch.
    centre = cfg.poses[min(1, len(cfg.poses) - 1)]
    for switch in (False, True):
        for law in ('force_feedback', 'siso_force', 'isotropic_force'):
            params = _params(law, final[('filter20', law)], cfg.sample_rate, model_file)
            r = metric_run(centre, params, cfg, 2, {'grip': False}, grip_switch=switch)
            r.update({'condition': 'grip_released', 'q': list(centre),
                      'pose_kind': 'identified', 'law': law, 'grip_switch': switch})
            runs.append(r)
            log(f'metric grip released, switch {"on" if switch else "off"}, {law}: force '
                f'command peak {r["force_command_peak_n"]:.1f} N, excursion '
                f'{r["excursion_m"] * 1000:.1f} mm, saturated {r["saturated_samples"]}')
    summary['metric'] = [{k: v for k, v in r.items() if not k.startswith(('sigma', 'T_'))
                          and k != 'frequencies_hz'} for r in runs]
    np.savez(out / 'sigma.npz', **{f'{i}_{key}': r[key] for i, r in enumerate(runs)
                                   for key in ('frequencies_hz', 'sigma_meas', 'sigma_true')})
    summary['wall_s'] = time.monotonic() - t0
    figures = []
    if plots:
        figures = _plots(out, idents['coulomb'], runs, cfg)
    (out / 'metrics.json').write_text(json.dumps(summary, indent=2, default=_json))
    (out / 'report.md').write_text(_report(summary, idents, runs, figures, cfg))
    summary['figures'] = [str(f) for f in figures]
    summary['runs'] = runs
    summary['idents'] = idents
    return summary


def _ident_summary(r: dict) -> dict[str, Any]:
    truth = r['truth']
    return {
        'q': r['q'],
        'total': r['total'].as_dict(), 'hand': r['hand'].as_dict(),
        'total_std': {k: getattr(r['fit_total'], 'std_' + k).tolist() for k in 'MBK'},
        'hand_std': {k: getattr(r['fit_hand'], 'std_' + k).tolist() for k in 'MBK'},
        'fit_error_total': r['fit_total'].fit_error.tolist(),
        'fit_error_hand': r['fit_hand'].fit_error.tolist(),
        'truth_total': truth['total'].as_dict(), 'truth_hand': truth['hand'].as_dict(),
        'coulomb_tool_n': truth['coulomb_tool_n'],
        'error_total_percent': _errors(r['total'], truth['total']),
        'error_hand_percent': _errors(r['hand'], truth['hand']),
        'saturated_samples': r['saturated_samples'],
    }


def _json(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    if hasattr(v, 'as_dict'):
        return v.as_dict()
    raise TypeError(f'{type(v)} is not JSON serializable')


def _plots(out: Path, idents: list, runs: list, cfg: StudyConfig) -> list[Path]:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from haptic_controllers.identification import evaluate

    figs = []
    for pi, r in enumerate(idents):
        fig, axes = plt.subplots(4, 4, figsize=(13, 10), sharex=True)
        f = r['frequencies_hz']
        fd = np.geomspace(f[0], f[-1], 200)
        for col, (name, Z, model) in enumerate((('Z_H', r['Z_H'], r['hand']),
                                                ('Z_T', r['Z_T'], r['total']))):
            Zf = evaluate(model.M, model.B, model.K, fd)
            for i in range(2):
                for j in range(2):
                    ax_m = axes[2 * i, 2 * col + j]
                    ax_p = axes[2 * i + 1, 2 * col + j]
                    ax_m.loglog(f, np.abs(Z[:, i, j]), 'o', ms=3, label='data')
                    ax_m.loglog(fd, np.abs(Zf[:, i, j]), '-', label='fit')
                    ax_p.semilogx(f, np.degrees(np.angle(Z[:, i, j])), 'o', ms=3)
                    ax_p.semilogx(fd, np.degrees(np.angle(Zf[:, i, j])), '-')
                    ax_m.set_title(f'{name}[{i},{j}] |.| [N/m]', fontsize=8)
                    ax_p.set_title(f'{name}[{i},{j}] phase [deg]', fontsize=8)
        axes[0, 0].legend(fontsize=7)
        for ax in axes[-1]:
            ax.set_xlabel('frequency [Hz]')
        fig.suptitle(f'Identified impedances at q = {np.round(r["q"], 3).tolist()} rad '
                     '(Lee et al. 2004, eqs 10-11)')
        fig.tight_layout()
        path = out / f'bode_pose{pi}.png'
        fig.savefig(path, dpi=90)
        plt.close(fig)
        figs.append(path)
    styles = {'open_loop': ('k', 'open loop'), 'force_feedback': ('tab:green', 'force_feedback'),
              'siso_force': ('tab:blue', 'SISO'), 'isotropic_force': ('tab:red', 'MIMO')}
    for cond in dict.fromkeys(r['condition'] for r in runs):
        if cond == 'grip_released':
            continue
        sel = [r for r in runs if r['condition'] == cond]
        poses = list(dict.fromkeys(tuple(r['q']) for r in sel))
        fig, axes = plt.subplots(2, len(poses), figsize=(3.6 * len(poses), 6.5), squeeze=False,
                                 sharey=True)
        for c, q in enumerate(poses):
            for row, key in enumerate(('sigma_meas', 'sigma_true')):
                ax = axes[row, c]
                for r in sel:
                    if tuple(r['q']) != q:
                        continue
                    color, label = styles[r['law']]
                    s = r[key]
                    ax.semilogx(r['frequencies_hz'], s[:, 0], '-', color=color, label=label)
                    ax.semilogx(r['frequencies_hz'], s[:, 1], ':', color=color)
                ax.axhline(ISOTROPIC_THRESHOLD, color='gray', lw=0.8)
                ax.set_ylim(0, 2.0)
                ticks = [t for t in (0.5, 1, 2, 5, 10, 20) if t <= r['frequencies_hz'][-1]]
                ax.set_xticks(ticks, [f'{t:g}' for t in ticks])
                ax.minorticks_off()
                ax.set_title(f'q={np.round(q, 2).tolist()} {"measured" if row == 0 else "true"}',
                             fontsize=8)
                ax.set_xlabel('frequency [Hz]')
        axes[0, 0].set_ylabel('singular values of T - I')
        axes[1, 0].set_ylabel('singular values of T - I')
        axes[0, 0].legend(fontsize=7)
        fig.suptitle(f'{cond}: sigma(T(jw) - I), max solid, min dotted '
                     '(Lee et al. 2004, Figs 5 and 16)')
        fig.tight_layout()
        path = out / f'sigma_{cond}.png'
        fig.savefig(path, dpi=90)
        plt.close(fig)
        figs.append(path)
    return figs


def _mat_str(m) -> str:
    m = np.asarray(m)
    return '[' + '; '.join(' '.join(f'{v:8.3f}' for v in row) for row in m) + ']'


def _report(summary: dict, idents: dict, runs: list, figures: list, cfg: StudyConfig) -> str:
    lines = ['# Isotropic force control on the simulated rig (Lee et al. 2004)', '',
             f'Wall time {summary["wall_s"]:.0f} s. Period {cfg.period_samples / cfg.sample_rate}'
             f' s, {cfg.periods} periods ({cfg.skip} discarded), excited '
             f'{len(cfg.ident_bins)} lines (identification) and {len(cfg.metric_bins)} (metric).',
             '', '## Identified models against the truth', '']
    for tag, rows in idents.items():
        lines.append(f'### Coulomb friction {"off" if tag == "nocoulomb" else "on"}')
        lines.append('')
        for r in rows:
            t = r['truth']
            e_t, e_h = _errors(r['total'], t['total']), _errors(r['hand'], t['hand'])
            lines += [
                f'q = {np.round(r["q"], 4).tolist()} rad ({r["total"].method} / '
                f'{r["hand"].method}; roots max real part Z_T '
                f'{np.max(r["total"].roots.real):.2f}, Z_H {np.max(r["hand"].roots.real):.2f})',
                '', '| | identified | true | max error [%] |', '|---|---|---|---|']
            for name in 'MBK':
                lines.append(f'| {name}_T | {_mat_str(getattr(r["total"], name))} | '
                             f'{_mat_str(getattr(t["total"], name))} | {e_t[name]:.2f} |')
            for name in 'MBK':
                lines.append(f'| {name}_H | {_mat_str(getattr(r["hand"], name))} | '
                             f'{_mat_str(getattr(t["hand"], name))} | {e_h[name]:.2f} |')
            lines += ['', f'Coulomb friction mapped to the tool (|J^-T| f_c): '
                      f'{np.round(t["coulomb_tool_n"], 3).tolist()} N', '']
    b_h = summary['identification']['nocoulomb'][min(1, len(cfg.poses) - 1)]['hand']['B']
    lines += ['### Hand damping', '',
              f'B_H, Coulomb off: {_mat_str(b_h)} (true {DeviceConfig.b_h}). The device reports '
              'the force of the sample instant; what is left is aliasing of the sampled force '
              '(docs/isotropic_force.md).', '']
    lines += ['## Designs (from the identified models)', '', '| law | force filter | gain | '
              'lag zero [Hz] | predicted bandwidth per pose [Hz] |', '|---|---|---|---|---|']
    for key, d in summary['design'].items():
        fo, law = key.split('_', 1)
        fc = FILTERS[fo][1]
        lines.append(f'| {law} | {f"{fc:g} Hz" if FILTERS[fo][0] else "off"} | '
                     f'{np.round(d["gain"], 3).tolist()} | {d["lag_zero_hz"]} | '
                     f'{[round(v, 2) for v in d["predicted_bandwidth_hz"]]} |')
    lines += ['', '## Isotropic bandwidth [Hz] (measured force / true force)', '',
              '| condition | pose | kind | open loop | force_feedback | SISO | MIMO | MIMO / best '
              'SISO-type | saturated samples (MIMO) |', '|---|---|---|---|---|---|---|---|---|']
    conds = [c for c in dict.fromkeys(r['condition'] for r in runs) if c != 'grip_released']
    for cond in conds:
        for q in dict.fromkeys(tuple(r['q']) for r in runs if r['condition'] == cond):
            by = {r['law']: r for r in runs if r['condition'] == cond and tuple(r['q']) == q}
            cells = [f'{_fmt_bw(by[law]["bw_meas"])} / {_fmt_bw(by[law]["bw_true"])}'
                     for law in LAWS]
            base = max([by[law]['bw_meas'] or 0.0 for law in ('force_feedback', 'siso_force')])
            mimo = by['isotropic_force']['bw_meas'] or 0.0
            ratio = f'{mimo / base:.1f}' if base > 0 else 'inf'
            lines.append(f'| {cond} | {np.round(q, 3).tolist()} | {by["open_loop"]["pose_kind"]} '
                         f'| {" | ".join(cells)} | {ratio} | '
                         f'{by["isotropic_force"]["saturated_samples"]} |')
    lines += ['', '## Grip released (centre pose, filter on, Coulomb on)', '',
              '| law | grip switch | force command peak [N] | tool excursion [mm] | '
              'torque peak [Nm] | saturated samples |', '|---|---|---|---|---|---|']
    for r in runs:
        if r['condition'] == 'grip_released':
            lines.append(f'| {r["law"]} | {"on" if r.get("grip_switch") else "off"} | '
                         f'{r["force_command_peak_n"]:.1f} | '
                         f'{r["excursion_m"] * 1000:.1f} | '
                         f'{np.round(r["torque_peak"], 2).tolist()} | {r["saturated_samples"]} |')
    lines += ['', '## Plots', ''] + [f'- {Path(f).name}' for f in figures]
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """``haptic_experiment isotropic`` (module docstring); ``isotropic graph``: the graph route."""
    argv = list(argv) if argv is not None else []
    if argv[:1] == ['graph']:
        from hil_bridge.workbench.isotropic_graph import main as graph_main

        return graph_main(argv[1:])
    if argv[:1] == ['notch']:
        from hil_bridge.workbench.isotropic_notch import main as notch_main

        return notch_main(argv[1:])
    if argv[:1] == ['bound']:
        from hil_bridge.workbench.isotropic_bound import main as bound_main

        return bound_main(argv[1:])
    parser = argparse.ArgumentParser(prog='haptic_experiment isotropic',
                                     epilog='haptic_experiment isotropic graph --help: the same '
                                     'identification and metric through the ROS graph; '
                                     'isotropic notch --help: notch stages in g; '
                                     'isotropic bound --help: what no compensator passes')
    parser.add_argument('--short', action='store_true', help='the short form (test suite)')
    parser.add_argument('--out', default='results/isotropic')
    parser.add_argument('--no-plots', action='store_true')
    parser.add_argument('--conditions', nargs='+', choices=tuple(CONDITIONS), default=None,
                        metavar='CONDITION',
                        help=f'metric conditions to run (default: all of {", ".join(CONDITIONS)}; '
                        'the identification and the grip-released runs always run)')
    args = parser.parse_args(argv)
    cfg = StudyConfig.short() if args.short else StudyConfig()
    summary = run_study(Path(args.out), cfg, plots=not args.no_plots,
                        conditions=tuple(args.conditions) if args.conditions else None)
    print(f'wall {summary["wall_s"]:.0f} s. Report: {Path(args.out) / "report.md"}')
    return 0
