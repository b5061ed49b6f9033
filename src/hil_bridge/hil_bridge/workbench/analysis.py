"""Analysis of recorded runs: bags into numpy arrays, alignment by stamp, the thesis' measures.

ROS-free: bags are read with the ``rosbags`` reader, which decodes every type (haptic_msgs
included) from the definitions stored in the bag, so a notebook needs neither ROS nor the
workspace::

    from hil_bridge.workbench.analysis import load_bag, aligned, hold_table, motion_error
    rec = load_bag('results/static_holds/bag')
    t, f_meas, f_ve = aligned(rec, ('/force_sensor/wrench', 'force'),
                              ('/virtual_env/wrench', 'force'))
    motion_error(f_meas[:, :2], f_ve[:, :2])

Measures (Wen's thesis, chapter 5):

* force error per hold (Table 5.2): ``|(|F_meas| - |F_theory|)| / |F_theory|`` of the forces
  averaged over the end of each hold, in percent;
* force error over a motion (Table 5.3, Figs 5.18 and 5.23): root mean square of
  ``F_meas - F_theory`` over the root mean square of ``F_theory``, in percent;
* range of the acceleration estimate, raw backward difference of the velocity and Butterworth
  filtered (Figs 5.10 and 5.12);
* torque saturation: samples where the computed torque exceeds the motor limit (Figs 5.11, 5.13);
* rendered impedance: least-squares fit of ``F = -(M a + B v + K x) + c`` per axis.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from hil_bridge.workbench.errors import WorkbenchError

__all__ = [
    'AnalysisError',
    'Recording',
    'acceleration_estimate',
    'aligned',
    'fit_impedance',
    'hold_table',
    'load_bag',
    'magnitude_error_percent',
    'motion_error',
    'saturation_count',
    'signal_range',
    'windows_from_durations',
]

class AnalysisError(WorkbenchError):
    """A bag, topic or field is missing, or the data do not allow the measure."""


@dataclass
class Recording:
    """A bag as arrays: ``topics[topic][field]`` with ``'stamp'`` [ns] and ``'t'`` [s] per topic.

    Vectors (geometry_msgs Vector3/Point) become columns ``[x, y, z]``; arrays become rows.
    ``parameters`` holds the params file the recorder stored (``{node: {name: value}}``).
    """

    path: Path
    topics: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    types: dict[str, str] = field(default_factory=dict)
    counts: dict[str, int] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    parameters: dict[str, dict] = field(default_factory=dict)
    messages: dict[str, list] = field(default_factory=dict)

    def __getitem__(self, topic: str) -> dict[str, np.ndarray]:
        """Arrays of ``topic``."""
        try:
            return self.topics[topic]
        except KeyError:
            raise AnalysisError(
                f'topic {topic!r} is not in {self.path}; recorded: {sorted(self.topics)}'
            ) from None

    def field(self, topic: str, name: str) -> np.ndarray:
        """Array of field ``name`` of ``topic``."""
        data = self[topic]
        if name not in data:
            raise AnalysisError(f'{topic} has no field {name!r}; fields: {sorted(data)}')
        return data[name]


def load_bag(
    path: Path | str,
    topics: Iterable[str] | None = None,
    keep_messages: bool = False,
    start: float | None = None,
    stop: float | None = None,
) -> Recording:
    """Read a rosbag2 bag into arrays by topic (module docstring), streamed.

    The arrays of each topic are preallocated from the bag's message counts and filled block by
    block from the messages' bytes (:mod:`hil_bridge.workbench.bagstream`), so memory grows by the
    arrays, not by one Python object per message.

    Args:
        path: bag folder (with ``metadata.yaml``).
        topics: topics to load (default: all).
        keep_messages: also keep the decoded messages in ``Recording.messages``.
        start: beginning of a time window [s] of bag time (header stamps), ``start <= t``;
            ``None``: from the beginning.
        stop: end of the window [s], ``t < stop``; ``None``: to the end.

    Returns:
        The :class:`Recording`; each topic's arrays are sorted by header stamp (bag timestamp for
        messages without a header).

    Raises:
        AnalysisError: not a bag, or a damaged one (whatever the reader met: a truncated or
            overwritten file, metadata that does not parse); a bag whose recorder was killed is
            made readable by ``haptic_experiment recover BAG``.
    """
    path = Path(path)
    if not (path / 'metadata.yaml').is_file():
        raise AnalysisError(f'{path} is not a rosbag2 bag (no metadata.yaml)')
    if start is not None and stop is not None and not stop > start:
        raise AnalysisError(f'the time window needs stop > start, got [{start}, {stop}) s')
    try:
        return _load_bag(path, topics, keep_messages, start, stop)
    except AnalysisError:
        raise
    except Exception as exc:  # noqa: BLE001 (a damaged file fails the reader in many ways)
        raise AnalysisError(
            f'{path}: damaged or unreadable bag ({type(exc).__name__}: {exc}); a bag whose '
            'recorder was killed is made readable by `haptic_experiment recover BAG`') from exc


def _load_bag(path: Path, topics: Iterable[str] | None, keep_messages: bool,
              start: float | None, stop: float | None) -> Recording:
    from hil_bridge.workbench.bagstream import read_arrays

    rec = Recording(path=path)
    info = yaml.safe_load((path / 'metadata.yaml').read_text()) or {}
    if not isinstance(info, dict):
        raise AnalysisError(f'{path}/metadata.yaml is not a rosbag2 metadata mapping')
    custom = (info.get('rosbag2_bagfile_information') or {}).get('custom_data')
    rec.custom_data = dict(custom or {})
    rec.topics, rec.types, rec.counts, messages = read_arrays(
        path, topics, start=start, stop=stop, keep_messages=keep_messages)
    if keep_messages:
        rec.messages = messages
    if 'parameters' in rec.custom_data:
        tree = yaml.safe_load(rec.custom_data['parameters']) or {}
        rec.parameters = {
            node: (section or {}).get('ros__parameters', {}) for node, section in tree.items()
        }
    return rec


def aligned(rec: Recording, *selections: tuple[str, str]) -> tuple[np.ndarray, ...]:
    """Arrays of several (topic, field) pairs at the stamps common to all of them.

    Args:
        rec: the recording.
        selections: ``(topic, field)`` pairs.

    Returns:
        ``(t, a_1, a_2, ...)``: the common stamps [s] and each field at those stamps.
    """
    if not selections:
        raise AnalysisError('aligned() needs at least one (topic, field)')
    common = None
    for topic, _ in selections:
        stamps = rec[topic]['stamp']
        common = stamps if common is None else np.intersect1d(common, stamps)
    out = [common * 1e-9]
    for topic, name in selections:
        stamps = rec[topic]['stamp']
        index = np.searchsorted(stamps, common)
        out.append(np.asarray(rec.field(topic, name))[index])
    return tuple(out)


def magnitude_error_percent(f_meas: np.ndarray, f_theory: np.ndarray) -> float:
    """Table 5.2 error: ``| |F_meas| - |F_theory| | / |F_theory|`` [%] of two force vectors."""
    theory = float(np.linalg.norm(f_theory))
    if theory == 0.0:
        raise AnalysisError('the theoretical force is zero: the relative error is undefined')
    return abs(float(np.linalg.norm(f_meas)) - theory) / theory * 100.0


def windows_from_durations(
    durations: Sequence[float], average_s: float, end_margin_s: float = 0.0, t0: float = 0.0
) -> list[tuple[float, float]]:
    """The last ``average_s`` seconds of each hold of consecutive ``durations`` [s]."""
    ends = t0 + np.cumsum(durations)
    return [(float(e - average_s - end_margin_s), float(e - end_margin_s)) for e in ends]


def hold_table(
    t: np.ndarray,
    position: np.ndarray,
    f_meas: np.ndarray,
    f_theory: np.ndarray,
    windows: Sequence[tuple[float, float]],
) -> list[dict]:
    """Table 5.2: per hold, mean position, theoretical and measured force magnitude, error.

    Args:
        t: sample times [s].
        position: tool position per sample, base_link [m] (N x 2).
        f_meas: measured force per sample [N] (N x 2).
        f_theory: theoretical (VE) force per sample [N] (N x 2).
        windows: ``(t_start, t_end)`` of the part of each hold that is averaged [s].

    Returns:
        One dict per hold: ``x, y`` [m], ``f_theory, f_meas`` [N] (magnitudes of the mean forces),
        ``error_percent`` (Table 5.2; ``None`` where the theoretical force is zero),
        ``vector_error`` [N] (``|mean(F_meas - F_theory)|``).
    """
    rows = []
    for start, end in windows:
        sel = (t > start) & (t <= end)
        if not np.any(sel):
            raise AnalysisError(f'no sample in the hold window ({start}, {end}] s')
        fm = f_meas[sel].mean(axis=0)
        ft = f_theory[sel].mean(axis=0)
        p = position[sel].mean(axis=0)
        rows.append({
            'x': float(p[0]),
            'y': float(p[1]),
            'f_theory': float(np.linalg.norm(ft)),
            'f_meas': float(np.linalg.norm(fm)),
            # A hold with no theoretical force has no relative error (None): see vector_error.
            'error_percent': (magnitude_error_percent(fm, ft) if np.linalg.norm(ft) > 0
                              else None),
            'vector_error': float(np.linalg.norm(fm - ft)),
            'samples': int(sel.sum()),
        })
    return rows


def motion_error(f_meas: np.ndarray, f_theory: np.ndarray) -> dict:
    """Force error over a motion (Table 5.3 / Fig 5.23).

    Returns:
        ``nrmse_percent`` = ``100 rms(|F_meas - F_theory|) / rms(|F_theory|)``, ``rmse`` [N],
        ``max_abs`` [N] (largest ``|F_meas - F_theory|``), ``rms_theory`` [N].
    """
    f_meas = np.asarray(f_meas, dtype=float)
    f_theory = np.asarray(f_theory, dtype=float)
    if f_meas.shape != f_theory.shape or f_meas.size == 0:
        raise AnalysisError(
            f'force arrays must have the same non-empty shape, got {f_meas.shape} and '
            f'{f_theory.shape}'
        )
    err = np.linalg.norm(np.atleast_2d(f_meas - f_theory).reshape(len(f_meas), -1), axis=1)
    ref = np.linalg.norm(np.atleast_2d(f_theory).reshape(len(f_theory), -1), axis=1)
    rms_ref = float(np.sqrt(np.mean(ref**2)))
    rmse = float(np.sqrt(np.mean(err**2)))
    if rms_ref == 0.0:
        raise AnalysisError('the theoretical force is zero over the whole motion')
    return {
        'nrmse_percent': 100.0 * rmse / rms_ref,
        'rmse': rmse,
        'max_abs': float(err.max()),
        'rms_theory': rms_ref,
    }


def acceleration_estimate(
    t: np.ndarray, velocity: np.ndarray, cutoff_hz: float = 0.0, order: int = 2
) -> np.ndarray:
    """Backward-difference acceleration of a sampled velocity, optionally Butterworth filtered.

    ``a_k = (v_k - v_{k-1}) / T`` (thesis 4.6), then, when ``cutoff_hz > 0``, the causal
    ``order``-th order Butterworth low-pass at ``cutoff_hz`` (the thesis' 20 Hz), as a DSP applies
    it sample by sample.

    Args:
        t: sample times [s] (uniform).
        velocity: velocities (N or N x n) [unit/s].
        cutoff_hz: cut-off [Hz]; 0 = raw difference.
        order: filter order.
    """
    from scipy.signal import butter, lfilter, lfilter_zi

    t = np.asarray(t, dtype=float)
    v = np.asarray(velocity, dtype=float)
    if len(t) < 3:
        raise AnalysisError('at least 3 samples are needed for an acceleration estimate')
    period = float(np.median(np.diff(t)))
    acc = np.zeros_like(v)
    acc[1:] = np.diff(v, axis=0) / period
    if cutoff_hz > 0.0:
        nyquist = 0.5 / period
        if cutoff_hz >= nyquist:
            raise AnalysisError(f'cutoff {cutoff_hz} Hz must be below Nyquist {nyquist} Hz')
        b, a = butter(order, cutoff_hz / nyquist)
        zi = lfilter_zi(b, a)
        zi = zi[:, None] * acc[0] if acc.ndim > 1 else zi * acc[0]
        acc, _ = lfilter(b, a, acc, axis=0, zi=zi)
    return acc


def signal_range(x: np.ndarray) -> dict:
    """Range of a signal per column: ``min``, ``max``, ``peak`` (largest ``|x|``), ``p99``."""
    x = np.asarray(x, dtype=float)
    return {
        'min': np.min(x, axis=0).tolist(),
        'max': np.max(x, axis=0).tolist(),
        'peak': np.max(np.abs(x), axis=0).tolist(),
        'p99': np.percentile(np.abs(x), 99, axis=0).tolist(),
    }


def saturation_count(torque_computed: np.ndarray, limits: Sequence[float]) -> list[int]:
    """Samples per joint where ``|torque_computed| > limit`` (the guard clips them) [samples]."""
    tau = np.atleast_2d(np.asarray(torque_computed, dtype=float))
    lim = np.asarray(limits, dtype=float)
    return [int(n) for n in np.sum(np.abs(tau) > lim[None, :], axis=0)]


def fit_impedance(
    x: np.ndarray, v: np.ndarray, a: np.ndarray, f: np.ndarray,
    terms: Sequence[str] = ('M', 'B', 'K'),
) -> dict:
    """Rendered impedance per axis by least squares: ``F = -(M a + B v + K x) + c``.

    Args:
        x: position [m] (N x n).
        v: velocity [m/s] (N x n).
        a: acceleration [m/s^2] (N x n).
        f: force the device applies to the hand [N] (N x n), the project's sign convention.
        terms: which of ``M``, ``B``, ``K`` to fit (the others are taken as 0).

    Returns:
        ``{'M': [...], 'B': [...], 'K': [...], 'offset': [...], 'r2': [...]}`` per axis.
    """
    columns = {'M': np.asarray(a, float), 'B': np.asarray(v, float), 'K': np.asarray(x, float)}
    f = np.asarray(f, dtype=float)
    if f.ndim == 1:
        f = f[:, None]
        columns = {k: c[:, None] if c.ndim == 1 else c for k, c in columns.items()}
    n_axes = f.shape[1]
    out: dict = {k: [0.0] * n_axes for k in ('M', 'B', 'K')}
    out['offset'] = [0.0] * n_axes
    out['r2'] = [0.0] * n_axes
    for j in range(n_axes):
        design = np.column_stack([-columns[k][:, j] for k in terms] + [np.ones(len(f))])
        coef, *_ = np.linalg.lstsq(design, f[:, j], rcond=None)
        for k, c in zip(terms, coef[:-1], strict=True):
            out[k][j] = float(c)
        out['offset'][j] = float(coef[-1])
        resid = f[:, j] - design @ coef
        total = float(np.sum((f[:, j] - f[:, j].mean()) ** 2))
        out['r2'][j] = 1.0 - float(np.sum(resid**2)) / total if total > 0 else 0.0
    return out
