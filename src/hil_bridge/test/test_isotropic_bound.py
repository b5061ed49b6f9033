"""The bound study (Lee et al. 2004, 3.1 and 5.3): bounds of the common lags, the rich g.

The rich family's second-order stages are in the compensator both the design's prediction and
the controller use; a short metric run of a rich MIMO design tracks as predicted.
"""

import dataclasses
import math

import numpy as np
import pytest

from haptic_controllers.identification import isotropic_bandwidth, isotropic_error
from haptic_controllers.impedance import ImpedanceController
from haptic_controllers.isotropic import load_models
from haptic_controllers.loop_bounds import bode_bandwidth_bound
from hil_bridge.workbench import isotropic_bound as ib
from hil_bridge.workbench import isotropic_study as st

MODELS = 'isotropic_models.yaml'  # shipped: identified by the study, Coulomb friction on
CENTRE = (0.0, math.pi / 2)
ISO = 1.0 - 1.0 / math.sqrt(2.0)
# A rich design (lag 40 / 3 Hz, a lead over the 50 Hz filter to 70 Hz, a double lead
# 300 -> 450 Hz, low-pass 200 Hz): the best start of a coarse grid of the family.
CORNERS = (40.0, 3.0, 70.0, 1.0, 200.0, 300.0, 450.0)


def test_bounds_of_the_common_lags():
    cfg = st.StudyConfig.short()
    rows = {r['filter']: r for r in ib.bounds(cfg, taps=(4,), grid=100, log=lambda *a: None)}
    # The plain bound is the filter's and the delay's alike: the Bode integral (180.4 Hz).
    for r in rows.values():
        assert r['bode_hz'] == pytest.approx(bode_bandwidth_bound(1000.0), rel=1e-12)
        for f in r['fir']:
            assert 0.0 < f['bandwidth_hz'] < r['bode_hz']
            if f['mt_max'] is not None:
                assert f['bandwidth_hz'] < r['bode_true_peak_hz']
                assert f['true_peak'] <= ib.MT_MAX * 1.02
    # The true force's peak bounded through the filter: the narrower filter bounds more.
    assert (rows['filter20']['bode_true_peak_hz'] < rows['filter50']['bode_true_peak_hz']
            < rows['nofilter']['bode_true_peak_hz'])


@pytest.fixture(scope='module')
def rich():
    cfg = st.StudyConfig.short()
    sch = load_models(MODELS)
    totals = [sch.total_at(q) for q in cfg.poses]
    saved = ib.START
    ib.START = CORNERS
    try:
        d = ib.search('isotropic_force', sch.hand, totals, cfg, evals=1, log=lambda *a: None)
    finally:
        ib.START = saved
    return cfg, sch, d


def test_rich_design_predicts_with_its_sections_and_the_controller_runs_them(rich):
    cfg, sch, d = rich
    assert d['sections'] == [list(c) for c in ib.rich_design(CORNERS)['sections']]
    params = st._params('isotropic_force', d, cfg.sample_rate, MODELS)
    law = ImpedanceController(params)._force_loop
    cw = ib._wide(cfg)
    f = np.asarray(cw.metric_bins) * cw.sample_rate / cw.period_samples
    fo, fc = st.FILTERS['filter50']
    lags = st._lags(cw, f, fo, cw.device, fc)
    # The predicted bandwidth at the centre pose from the controller's own g (independently of
    # design_gain's scan): T = (I + L)^-1 L, L = H_s P H_a G.
    total = sch.total_at(CENTRE)
    G = law.g.response(f)[:, None, None] * (total.response(f)
                                            @ np.linalg.inv(sch.hand.response(f)))
    P = sch.hand.response(f) @ np.linalg.inv(total.response(f))
    bw = isotropic_bandwidth(f, isotropic_error(st.predicted('isotropic_force', G, P,
                                                             lags)['T_meas'])[:, 0])
    assert d['predicted_bandwidth_hz'][1] == pytest.approx(bw, rel=1e-9)


def test_rich_mimo_design_measured_as_predicted(rich):
    cfg, _, d = rich
    cfg = dataclasses.replace(cfg, periods=3, skip=1)
    params = st._params('isotropic_force', d, cfg.sample_rate, MODELS)
    fo, fc = st.FILTERS['filter50']
    r = st.metric_run(CENTRE, params, ib._wide(cfg), filter_order=fo, cutoff_hz=fc)
    assert r['saturated_samples'] == 0
    # Coulomb friction on, the identified (not the true) models: within 20 % of the prediction,
    # and past the 29.5 Hz of the default lines' reach only where predicted.
    assert r['bw_meas'] == pytest.approx(d['predicted_bandwidth_hz'][1], rel=0.2)


def test_bound_subcommand_refuses_a_missing_models_file(tmp_path, capsys):
    with pytest.raises(SystemExit):
        st.main(['bound', '--models', str(tmp_path / 'none.yaml'), '--out', str(tmp_path)])
    assert 'not found' in capsys.readouterr().err


@pytest.fixture(scope='module')
def youla():
    cfg = dataclasses.replace(st.StudyConfig.short(), periods=3, skip=1)
    return cfg, ib.youla_design(cfg, taps=24, grid=120, log=lambda *a: None)


def test_youla_design_is_the_loop_the_controller_closes(youla):
    cfg, y = youla
    sch = load_models(MODELS)
    law = ImpedanceController(ib.youla_params(y, cfg.sample_rate, MODELS))._force_loop
    f = np.linspace(1.0, y['band_hz'], 20)
    fo, fc = st.FILTERS['filter50']
    lags = st._lags(cfg, f, fo, cfg.device, fc)
    # The study's prediction with the controller's own G (its discrete inverse model) equals
    # the programme's S = 1 - H Q on the band: the plant inverted, the lags H.
    total = sch.total_at(CENTRE)
    S = st.predicted('isotropic_force', law.response(CENTRE, f),
                     st._plant(sch.hand, total, f), lags)['S']
    s_pred = np.linalg.svd(S, compute_uv=False)[:, 0]
    h = np.exp(-2j * np.pi * f / cfg.sample_rate)
    from scipy import signal as sg
    hq = sg.freqz(y['model_b'], y['model_a'], worN=f, fs=cfg.sample_rate)[1] * \
        np.polynomial.polynomial.polyval(h, y['taps'])
    np.testing.assert_allclose(s_pred, np.abs(1 - hq), atol=0.02)
    assert np.all(s_pred < ISO)
    assert y['true_peak'] <= ib.MT_MAX * 1.02 and y['ms_peak'] <= 2.0 * 1.02


def test_youla_mimo_loop_measured_as_predicted(youla):
    cfg, y = youla
    fo, fc = st.FILTERS['filter50']
    r = st.metric_run(CENTRE, ib.youla_params(y, cfg.sample_rate, MODELS), ib._wide(cfg),
                      filter_order=fo, cutoff_hz=fc)
    assert r['saturated_samples'] == 0
    # Coulomb friction on, identified models: within 15 % of the linear prediction.
    assert r['bw_meas'] == pytest.approx(y['predicted_bandwidth_hz'][0], rel=0.15)


def test_diagonal_models_are_the_per_axis_loop(tmp_path):
    sch = load_models(MODELS)
    q = (0.3, 1.1)
    path = ib.diagonal_models(sch, q, tmp_path / 'd.yaml')
    d = load_models(path)
    for name in 'MBK':
        full = getattr(sch.total_at(q), name)
        np.testing.assert_allclose(getattr(d.total_at(q), name), np.diag(np.diag(full)),
                                   atol=1e-12)
        np.testing.assert_allclose(getattr(d.hand, name), np.diag(np.diag(getattr(sch.hand,
                                                                                 name))))
