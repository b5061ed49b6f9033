"""The ``multisine`` VE model: the periodic force of Lee et al. 2004, eq 9, injected as ``F_e``."""

from __future__ import annotations

import numpy as np
import pytest

from virtual_env.environment import VirtualEnvironment
from virtual_env.models import Multisine
from virtual_env.params import VirtualEnvParameterError, VirtualEnvParams

BINS = (1, 3, 5, 9)
N = 200
FS = 1000.0


def test_period_is_eq_9():
    """r[n] = sum_i b_i sin(w_i t_n + alpha_i), w_i = 2 pi bin_i / tau, alpha_i uniform (seed)."""
    ms = Multisine(BINS, N, FS, 0.5, 10.0, 7, (1.0, -2.0))
    alpha = np.random.default_rng(7).uniform(0.0, 2.0 * np.pi, len(BINS))
    f = np.array(BINS) * FS / N
    b = 0.5 * np.sqrt(1.0 + (f / 10.0) ** 2)
    t = np.arange(N) / FS
    r = sum(bi * np.sin(2 * np.pi * fi * t + ai) for bi, fi, ai in zip(b, f, alpha, strict=True))
    # Same sums in another order: rounding only.
    np.testing.assert_allclose(ms.period, r, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ms.values, np.outer(r, [1.0, -2.0]), rtol=0, atol=1e-12)
    # Its DFT: the amplitude b_i at the excited bins, nothing elsewhere (whole period).
    spec = np.fft.rfft(ms.period) * 2.0 / N
    np.testing.assert_allclose(np.abs(spec[list(BINS)]), b, rtol=1e-12)
    others = np.delete(np.abs(spec), list(BINS))
    assert others.max() < 1e-12


def test_environment_force_counts_samples_and_restarts():
    p = VirtualEnvParams(model='multisine', multisine_bins=BINS, multisine_period_samples=N,
                         multisine_amplitude=0.3, multisine_direction=(0.6, 0.8))
    ve = VirtualEnvironment(p)
    ms = Multisine(BINS, N, FS, 0.3, 0.0, p.multisine_seed, (0.6, 0.8))
    x, xd = np.array([0.3, 0.1]), np.zeros(2)
    forces = np.array([ve.impedance(x + 0.01 * k, xd, 1.0 / FS).force for k in range(2 * N + 5)])
    # The force does not depend on the motion; sample k is the k-th call, periodic in N.
    np.testing.assert_array_equal(forces, ms.values[np.arange(2 * N + 5) % N])
    # A multisine parameter change restarts the period; another parameter does not.
    ve.set_params(p.replace(M=3.0))
    assert np.array_equal(ve.impedance(x, xd, 1.0 / FS).force, ms.values[(2 * N + 5) % N])
    ve.set_params(ve.params.replace(multisine_seed=5))
    other = Multisine(BINS, N, FS, 0.3, 0.0, 5, (0.6, 0.8))
    assert np.array_equal(ve.impedance(x, xd, 1.0 / FS).force, other.values[0])
    # Admittance side: a free mass that the hand and the multisine force drive.
    tool = ve.impedance(x, xd, 1.0 / FS)
    s = ve.admittance(np.zeros(2), tool, 1.0 / FS)
    np.testing.assert_allclose(s.velocity, tool.force / 3.0 / FS, rtol=1e-9)
    assert s.potential_energy == 0.0 and not s.contact


@pytest.mark.parametrize('changes, match', [
    ({'multisine_bins': []}, 'multisine_bins'),
    ({'multisine_bins': [1, 1]}, 'multisine_bins'),
    ({'multisine_bins': [0, 3]}, 'multisine_bins'),
    ({'multisine_bins': [1, 100]}, 'multisine_bins'),
    ({'multisine_bins': [1.5]}, 'multisine_bins'),
    ({'multisine_period_samples': 3}, 'multisine_period_samples'),
    ({'multisine_amplitude': 0.0}, 'multisine_amplitude'),
    ({'multisine_corner_hz': -1.0}, 'multisine_corner_hz'),
    ({'multisine_seed': -1}, 'multisine_seed'),
    ({'multisine_direction': [1.0]}, 'multisine_direction'),
    ({'multisine_direction': [1.0, float('nan')]}, 'multisine_direction'),
])
def test_bad_multisine_parameters(changes, match):
    values = {'model': 'multisine', 'multisine_period_samples': 200, **changes}
    with pytest.raises(VirtualEnvParameterError, match=match):
        VirtualEnvParams.from_values(values)


def test_multisine_size_is_bounded():
    """A period or a line count that would take long to compute is refused, with the bound."""
    with pytest.raises(VirtualEnvParameterError, match='<= 100000'):
        VirtualEnvParams(model='multisine', multisine_period_samples=10**7)
    with pytest.raises(VirtualEnvParameterError, match='1 to 1000'):
        VirtualEnvParams(model='multisine', multisine_period_samples=100000,
                         multisine_bins=list(range(1, 1002)))
