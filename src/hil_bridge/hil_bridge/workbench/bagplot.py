"""Standard plots of any recording: ``haptic_experiment plot BAG``.

For bags of ``recorder_node`` in a lab and for the experiments' own (``results/<scenario>/bags/``),
from whatever of the loop's topics the bag holds:

* ``forces.png``: the force measured by the sensor (``/force_sensor/wrench``) against the force
  the virtual environment asks for (``/virtual_env/wrench``), x and y, and the force of the hand
  on the device where the simulator recorded it (``/device/ground_truth``), over time;
* ``tool_path.png``: the tool's path in ``base_link`` (ground truth, or the forward kinematics of
  the arm's model from ``/joint_states`` on a rig), with the hand's target when recorded;
* ``torques.png``: per joint, the torque asked for and the torque sent by the guard
  (``/torque_guard/status``, else ``/device/torque_cmd``), with the guard's torque limits (from the
  status, else the parameters stored with the bag, else the motors' 88.2 / 9.8 Nm);
* ``timing.png``: the interval between samples of ``/joint_states`` and, from ``/device/timing``,
  the lateness, the age of the applied command and the missed deadlines and commands.

Lines hold at most :data:`MAX_POINTS` points (evenly decimated), so a long recording plots in
about the time of reading it. A plot whose topics are missing is skipped and said so.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from hil_bridge.torque_guard import default_torque_limits
from hil_bridge.workbench.analysis import AnalysisError, Recording, load_bag

__all__ = ['MAX_POINTS', 'PLOT_TOPICS', 'main', 'plot_bag', 'tool_path']

MAX_POINTS = 20_000
# Motor torque limits when neither the guard's status nor the parameters say [Nm] (NSK
# Megatorque peak torques, Wen, thesis, 4.2.1).
PLOT_TOPICS = (
    '/force_sensor/wrench', '/virtual_env/wrench', '/device/ground_truth', '/joint_states',
    '/torque_guard/status', '/device/torque_cmd', '/device/timing',
    '/impedance_controller/state', '/admittance_controller/state',
)
DPI = 90


def _has(rec: Recording, topic: str) -> bool:
    return rec.counts.get(topic, 0) > 0


def _every(n: int) -> slice:
    return slice(None, None, max(1, int(np.ceil(n / MAX_POINTS))))


def _t0(rec: Recording) -> float:
    starts = [rec[t]['t'][0] for t in rec.topics if _has(rec, t) and t in PLOT_TOPICS]
    return min(starts) if starts else 0.0


def _save(fig, out: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    from hil_bridge.workbench.report import _fit_titles

    _fit_titles(fig)
    fig.tight_layout()
    path = out / name
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def _forces(rec, out, t0, notes) -> list[Path]:
    import matplotlib.pyplot as plt

    sources = [('/force_sensor/wrench', 'wrench.force', 'measured (sensor)', '-'),
               ('/virtual_env/wrench', 'wrench.force', 'VE', '--'),
               ('/device/ground_truth', 'interaction_force', 'true (simulator)', ':')]
    present = [s for s in sources if _has(rec, s[0])]
    if not present:
        notes.append('forces: no /force_sensor/wrench, /virtual_env/wrench or ground truth')
        return []
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for topic, name, label, style in present:
        data = rec[topic]
        sel = _every(len(data['t']))
        for j, ax in enumerate(axes):
            ax.plot(data['t'][sel] - t0, data[name][sel, j], style, lw=0.9, label=label)
    for ax, axis in zip(axes, 'xy', strict=True):
        ax.set_ylabel(f'F_{axis} [N]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='upper right')
    axes[1].set_xlabel('t [s]')
    axes[0].set_title('Force on the hand in base_link: measured vs the virtual environment')
    missing = [s[0] for s in sources[:2] if s not in present]
    if missing:
        notes.append(f'forces: {", ".join(missing)} not recorded')
    return [_save(fig, out, 'forces.png')]


def tool_path(rec: Recording) -> tuple[np.ndarray, np.ndarray | None, str] | None:
    """Tool positions in base_link (decimated), the hand's target or None, and their source.

    From the simulator's ground truth, else the arm model's forward kinematics of
    ``/joint_states``; ``None`` when the bag has neither.
    """
    if _has(rec, '/device/ground_truth'):
        truth = rec['/device/ground_truth']
        sel = _every(len(truth['t']))
        target = truth['hand_target'][sel, :2] if 'hand_target' in truth else None
        return truth['tool_position'][sel, :2], target, 'ground truth'
    if _has(rec, '/joint_states'):
        from haptic_device_sim.arm import ArmModel

        joints = rec['/joint_states']
        sel = _every(len(joints['t']))
        arm = ArmModel()
        xy = np.array([arm.forward_kinematics(q)[:2] for q in
                       np.asarray(joints['position'], float)[sel]])
        return xy, None, 'forward kinematics of /joint_states'
    return None


def _tool_path(rec, out, notes) -> list[Path]:
    import matplotlib.pyplot as plt

    path = tool_path(rec)
    if path is None:
        notes.append('tool path: no /device/ground_truth or /joint_states')
        return []
    xy, target, source = path
    fig, ax = plt.subplots(figsize=(6, 5.5))
    if target is not None:
        ax.plot(target[:, 0], target[:, 1], color='0.6', lw=0.8, label='hand target')
    ax.plot(xy[:, 0], xy[:, 1], lw=1.0, label=f'tool ({source})')
    ax.plot(xy[0, 0], xy[0, 1], 'go', label='start')
    ax.plot(xy[-1, 0], xy[-1, 1], 'rs', label='end')
    ax.set_xlabel('X [m]')
    ax.set_ylabel('Y [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title('Tool path in base_link')
    return [_save(fig, out, 'tool_path.png')]


def _limits(rec) -> tuple[np.ndarray, str]:
    if _has(rec, '/torque_guard/status') and 'torque_limit' in rec['/torque_guard/status']:
        lim = np.asarray(rec['/torque_guard/status']['torque_limit'], float)
        if lim.ndim == 2 and lim.shape[1]:
            return lim[-1], 'guard status'
    params = rec.parameters.get('/torque_guard') or rec.parameters.get('torque_guard') or {}
    if 'torque_limits' in params:
        return np.asarray(params['torque_limits'], float), 'guard parameters'
    return np.asarray(default_torque_limits()), 'motor peak torques'


def _torques(rec, out, t0, notes) -> list[Path]:
    import matplotlib.pyplot as plt

    lines = []
    if _has(rec, '/torque_guard/status'):
        guard = rec['/torque_guard/status']
        lines += [(guard, 'torque_requested', 'requested (guard input)', '-'),
                  (guard, 'torque_sent', 'sent (guard output)', '--')]
    elif _has(rec, '/device/torque_cmd'):
        lines.append((rec['/device/torque_cmd'], 'effort', 'sent (/device/torque_cmd)', '-'))
    for topic in ('/impedance_controller/state', '/admittance_controller/state'):
        if _has(rec, topic) and 'torque_computed' in rec[topic]:
            lines.append((rec[topic], 'torque_computed', f'computed ({topic.split("/")[1]})', ':'))
    lines = [ln for ln in lines if isinstance(ln[0].get(ln[1]), np.ndarray)
             and ln[0][ln[1]].ndim == 2 and ln[0][ln[1]].shape[1] >= 2]
    if not lines:
        notes.append('torques: no /torque_guard/status, /device/torque_cmd or controller state')
        return []
    limits, source = _limits(rec)
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for data, name, label, style in lines:
        sel = _every(len(data['t']))
        for j, ax in enumerate(axes):
            ax.plot(data['t'][sel] - t0, data[name][sel, j], style, lw=0.9, label=label)
    for j, ax in enumerate(axes):
        if j < len(limits):
            for sign in (1, -1):
                ax.axhline(sign * limits[j], color='tab:red', lw=0.8, alpha=0.7,
                           label=f'limit +-{limits[j]:g} Nm ({source})' if sign > 0 else None)
        ax.set_ylabel(f'joint {j + 1} [Nm]')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='upper right')
    axes[1].set_xlabel('t [s]')
    axes[0].set_title('Joint torques with the limits')
    return [_save(fig, out, 'torques.png')]


def _timing(rec, out, t0, notes) -> list[Path]:
    import matplotlib.pyplot as plt

    has_joints = _has(rec, '/joint_states') and rec.counts['/joint_states'] > 2
    has_timing = _has(rec, '/device/timing')
    if not (has_joints or has_timing):
        notes.append('timing: no /joint_states or /device/timing')
        return []
    fig, axes = plt.subplots(3, 1, figsize=(9, 6.5), sharex=True)
    if has_joints:
        t = rec['/joint_states']['t']
        dt = np.diff(rec['/joint_states']['stamp']) * 1e-6  # integer ns: exact intervals
        sel = _every(len(dt))
        axes[0].plot(t[1:][sel] - t0, dt[sel], lw=0.6)
        axes[0].ticklabel_format(axis='y', useOffset=False)
        rate = 1e3 / float(np.median(dt))
        axes[0].set_title(f'Loop timing: sample interval of /joint_states (median rate '
                          f'{rate:.0f} Hz)')
    else:
        axes[0].set_title('Loop timing')
    axes[0].set_ylabel('interval [ms]')
    if has_timing:
        timing = rec['/device/timing']
        tt = timing['t'] - t0
        sel = _every(len(tt))
        if 'lateness' in timing:
            axes[1].plot(tt[sel], 1e3 * np.asarray(timing['lateness'])[sel], lw=0.6,
                         label='lateness')
            axes[1].set_ylabel('lateness [ms]')
        if 'command_age_samples' in timing:
            ax2 = axes[1].twinx()
            ax2.plot(tt[sel], timing['command_age_samples'][sel], color='tab:orange', lw=0.6)
            ax2.set_ylabel('command age [samples]', color='tab:orange')
        for name, style in (('deadline_misses', '-'), ('missed_commands', '--'),
                            ('refused_commands', ':')):
            if name in timing:
                axes[2].plot(tt[sel], timing[name][sel], style, label=name.replace('_', ' '))
        axes[2].legend(fontsize=8, loc='upper left')
        axes[2].set_ylabel('count')
    else:
        notes.append('timing: no /device/timing (lateness, command age, misses)')
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[2].set_xlabel('t [s]')
    return [_save(fig, out, 'timing.png')]


def plot_bag(bag: Path | str, out: Path | str | None = None, start: float | None = None,
             stop: float | None = None) -> tuple[list[Path], list[str], Recording]:
    """Write the standard plots of a recording (module docstring).

    Args:
        bag: the bag folder.
        out: folder for the PNGs (default ``<bag>/plots``).
        start: beginning of a time window [s] of bag time, or ``None``.
        stop: end of the window [s], or ``None``.

    Returns:
        ``(figures, notes, recording)``: the PNG paths, what was skipped and why, the arrays.
    """
    import matplotlib

    matplotlib.use('Agg')
    bag = Path(bag)
    rec = load_bag(bag, PLOT_TOPICS, start=start, stop=stop)
    if not any(_has(rec, t) for t in PLOT_TOPICS):
        raise AnalysisError(f'{bag} holds none of the loop topics that are plotted: '
                            f'{", ".join(PLOT_TOPICS)}')
    out = Path(out) if out is not None else bag / 'plots'
    out.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    t0 = _t0(rec)
    figures = (_forces(rec, out, t0, notes) + _tool_path(rec, out, notes)
               + _torques(rec, out, t0, notes) + _timing(rec, out, t0, notes))
    return figures, notes, rec


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``haptic_experiment plot``."""
    parser.add_argument('bag', help='rosbag2 bag folder (with metadata.yaml)')
    parser.add_argument('--out', default=None, help='folder for the PNGs (default BAG/plots)')
    parser.add_argument('--start', type=float, default=None, help='window start [s], bag time')
    parser.add_argument('--stop', type=float, default=None, help='window end [s], bag time')


def main(args: argparse.Namespace) -> int:
    """``haptic_experiment plot``: write the plots, print what was written."""
    try:
        figures, notes, rec = plot_bag(args.bag, args.out, args.start, args.stop)
    except AnalysisError as exc:
        print(f'haptic_experiment plot: {exc}', file=sys.stderr)
        return 2
    spans = [(t, rec.counts[t], rec[t]['t']) for t in PLOT_TOPICS if _has(rec, t)]
    for topic, n, t in spans:
        rate = (n - 1) / (t[-1] - t[0]) if n > 1 and t[-1] > t[0] else 0.0
        print(f'{topic:<30} {n:>8} messages  {t[-1] - t[0]:8.2f} s  {rate:8.1f} Hz')
    for note in notes:
        print(f'skipped: {note}')
    for fig in figures:
        print(f'wrote {fig}')
    return 0
