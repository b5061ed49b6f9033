"""Reports that never print nan: a free-space scenario (force feedback, VE with K = B = 0).

The theoretical force is zero, so the relative force error has no meaning: ``metrics.json``
holds ``null`` for it with the reason, the absolute error (RMS of ``F_meas - F_theory``) instead,
and only finite numbers; the summary line, ``report.md`` and the plot titles say so.
"""

from __future__ import annotations

import json
import math
import re

import numpy as np
import yaml

from hil_bridge.workbench import experiment, report
from hil_bridge.workbench.analysis import hold_table
from hil_bridge.workbench.finite import finite_metrics

FREE_SPACE = {
    'name': 'free_space',
    'title': 'Free space (VE M-B-K with K = B = 0), force feedback K_F = 2',
    'controller': 'impedance',
    'sample_rate': 1000.0,
    'params': {'virtual_env': {'model': 'mbk', 'K': 0.0, 'B': 0.0, 'M': 1.0},
               'impedance_controller': {'variant': 'force_feedback', 'K_F': 2.0}},
    'operator': {'profile': 'sinusoid', 'amplitude': 0.01, 'frequency_hz': 2.0,
                 'direction': [0.0, 1.0]},
    'duration': 0.6,
    'settle_s': 0.2,
    'theory': 've_wrench',
    'report': 'motion',
}
NAN = re.compile(r'\b(nan|inf)\b', re.IGNORECASE)


def _strict(text: str):
    def refuse(name):
        raise AssertionError(f'metrics.json holds {name}')
    return json.loads(text, parse_constant=refuse)


def _figures(tree, path=''):
    if isinstance(tree, dict):
        for k, v in tree.items():
            if k != 'null_reasons':
                yield from _figures(v, f'{path}.{k}' if path else k)
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            yield from _figures(v, f'{path}[{i}]')
    else:
        yield path, tree


def _explained(path: str, reasons: dict) -> bool:
    while path:
        if path in reasons:
            return True
        cut = max(path.rfind('.'), path.rfind('['))
        path = path[:cut] if cut > 0 else ''
    return False


def test_free_space_report_has_no_nan_and_explains_its_nulls(tmp_path):
    path = tmp_path / 'free_space.yaml'
    path.write_text(yaml.safe_dump(FREE_SPACE))
    summary = experiment.run_scenario(path, tmp_path / 'out', progress=False)
    metrics = _strict((tmp_path / 'out' / 'metrics.json').read_text())
    (point,) = metrics['points']
    assert point['force_rms_theory_n'] == 0.0
    assert point['motion_error_percent'] is None
    assert 'zero' in point['null_reasons']['motion_error_percent']
    # The absolute error: the force feedback leaves the device's inertia felt, a few newtons.
    assert 0.5 < point['motion_rmse_n'] < 20.0
    for where, value in _figures(point):
        if isinstance(value, float):
            assert math.isfinite(value), where
        if value is None:
            assert _explained(where, point['null_reasons']), where
    headline = summary['headline']
    assert 'absolute' in headline and 'N RMS' in headline and not NAN.search(headline)
    text = (tmp_path / 'out' / 'report.md').read_text()
    assert not NAN.search(text), text
    assert 'a relative error has no meaning' in text
    assert not NAN.search(report.scenario_table(summary))


def test_nan_and_unexplained_nulls_become_explained_nulls():
    raw = {'a': float('nan'), 'b': [1.0, np.inf], 'c': None, 'd': np.float64(2.5),
           'fit': {'M': [None, None]}, 'null_reasons': {'fit.M': 'one frequency'}}
    out = finite_metrics(raw)
    assert out['a'] is None and out['b'] == [1.0, None] and out['d'] == 2.5
    assert set(out['null_reasons']) == {'a', 'b[1]', 'c', 'fit.M'}
    assert out['null_reasons']['fit.M'] == 'one frequency'
    json.dumps(out, allow_nan=False)


def test_hold_without_theoretical_force_has_no_relative_error():
    t = np.arange(1, 201) / 100.0
    f_theory = np.zeros((200, 2))
    f_theory[100:] = [3.0, 4.0]
    f_meas = f_theory + [0.3, 0.0]
    rows = hold_table(t, np.zeros((200, 2)), f_meas, f_theory, [(0.5, 1.0), (1.5, 2.0)])
    assert rows[0]['error_percent'] is None
    assert abs(rows[0]['vector_error'] - 0.3) < 1e-12
    assert rows[1]['error_percent'] > 0.0


def test_long_titles_fit_their_figure(tmp_path):
    """The extremes plot's title (scenario title, run label, error) is wrapped to its axes."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(9, 6), sharex=True)
    axes[0].set_title('Very stiff (K = 10000) and very soft (K = 0.01) environments, '
                      'model-based impedance: stiff K=10000, error 40.1 %')
    report._fit_titles(fig)
    fig.tight_layout()
    fig.canvas.draw()
    box = axes[0].title.get_window_extent()
    width = fig.get_figwidth() * fig.dpi
    assert box.x0 >= 0 and box.x1 <= width, (box, width)
    plt.close(fig)
