"""Kinematics and rigid-body dynamics of the planar 2-link arm, built by Pinocchio from its URDF.

The arm is the one of Wen's thesis (Appendix A, eqs 4.1-4.9). Every package that needs the arm's
kinematics or dynamics (device, virtual environment, controllers) uses this class with the URDF
shipped in ``share/haptic_device_sim/urdf/``, so that all of them agree on one model.

Usage::

    arm = ArmModel()                       # shipped URDF
    x = arm.forward_kinematics(q)          # tool position in base_link [m]
    J = arm.jacobian(q)                    # 2x2, d(x, y)/d(theta1, theta2) [m/rad]
    ddq = arm.forward_dynamics(q, dq, tau, f_tool=f)   # ABA, f: force on the tool [N]
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pinocchio as pin

from haptic_device_sim.errors import DeviceSimError

__all__ = [
    'ArmModel',
    'ArmModelError',
    'default_urdf_path',
    'urdf_torque_limits',
    'JOINT_NAMES',
    'TOOL_FRAME',
    'BASE_FRAME',
]

JOINT_NAMES = ('joint1', 'joint2')
TOOL_FRAME = 'tool'
BASE_FRAME = 'base_link'
URDF_FILE = 'two_link_arm.urdf'
PACKAGE = 'haptic_device_sim'
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
# Zero joint acceleration, read-only (Pinocchio takes it as a constant input).
_ZERO_ACCELERATION = np.zeros(2)
_ZERO_ACCELERATION.flags.writeable = False


class ArmModelError(DeviceSimError):
    """The arm model cannot be built or was given arguments of the wrong shape."""


def default_urdf_path() -> Path:
    """Return the shipped URDF: from the package's share/ when installed, else from the sources."""
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )

        try:
            path = Path(get_package_share_directory(PACKAGE)) / 'urdf' / URDF_FILE
            if path.is_file():
                return path
        except PackageNotFoundError:
            pass
    except ImportError:
        pass
    path = Path(__file__).resolve().parents[1] / 'urdf' / URDF_FILE
    if not path.is_file():
        raise ArmModelError(f'cannot find {URDF_FILE} in share/{PACKAGE}/urdf nor at {path}')
    return path


@functools.cache
def urdf_torque_limits() -> tuple[float, ...]:
    """The motors' torque limits [Nm] per joint of :data:`JOINT_NAMES`: the shipped URDF's efforts.

    The one place they are written (Wen, thesis 4.2.1: NSK Megatorque peak torques 88.2 and
    9.8 Nm); the device, the rig, the torque guard and the controllers default to them.
    """
    return tuple(float(v) for v in ArmModel().torque_limits)


class ArmModel:
    """Planar 2-link arm: forward kinematics, Jacobian, mass matrix, nonlinear effects, ABA.

    Rigid-body model ``I(theta) theta_dd + N(theta, theta_d) = tau + J^T f_tool`` (thesis eq 3.11
    with the sign of the errata: ``f_tool`` is the force of the operator's hand on the tool,
    in base_link). Positions are the tool point in base_link, x and y only (the arm is planar).

    Args:
        urdf_path: URDF of the arm; the shipped one when None.
        tool_frame: name of the end-effector frame in the URDF.
    """

    def __init__(self, urdf_path: str | Path | None = None, tool_frame: str = TOOL_FRAME) -> None:
        path = Path(urdf_path) if urdf_path is not None else default_urdf_path()
        if not path.is_file():
            raise ArmModelError(f'URDF not found: {path}')
        self.urdf_path = path
        self.model = pin.buildModelFromUrdf(str(path))
        if self.model.nq != 2 or self.model.nv != 2:
            raise ArmModelError(
                f'{path} has nq={self.model.nq}, nv={self.model.nv}; a planar 2-link arm with '
                'two revolute joints (nq = nv = 2) is required'
            )
        names = tuple(self.model.names[1:])
        if names != JOINT_NAMES:
            raise ArmModelError(f'{path} has joints {names}; expected {JOINT_NAMES}')
        if not self.model.existFrame(tool_frame):
            raise ArmModelError(f'{path} has no frame {tool_frame!r}')
        self.data = self.model.createData()
        self.tool_id = self.model.getFrameId(tool_frame)
        self.joint_names = JOINT_NAMES
        self.torque_limits = np.array(self.model.effortLimit, dtype=float)
        self.link_lengths = (
            float(self.model.jointPlacements[2].translation[0]),
            float(self.model.frames[self.tool_id].placement.translation[0]),
        )
        self.link_masses = (float(self.model.inertias[1].mass), float(self.model.inertias[2].mass))
        self._tool_joint = int(self.model.frames[self.tool_id].parentJoint)
        self._tool_body_inertia = self.model.inertias[self._tool_joint].copy()
        self.tool_payload = 0.0

    def set_tool_payload(self, mass: float) -> None:
        """Rigidly attach a point mass at the tool point (e.g. the gripping hand) [kg].

        Changes the dynamics of this instance only (mass matrix, nonlinear effects, ABA); 0
        removes the payload. Kinematics are unchanged.

        Raises:
            ArmModelError: for a negative or non-finite mass.
        """
        mass = float(mass)
        if not np.isfinite(mass) or mass < 0.0:
            raise ArmModelError(f'tool payload must be a finite mass >= 0 kg, got {mass}')
        point = pin.Inertia(
            mass, self.model.frames[self.tool_id].placement.translation.copy(), np.zeros((3, 3))
        )
        self.model.inertias[self._tool_joint] = self._tool_body_inertia + point
        self.tool_payload = mass

    @staticmethod
    def _vec(v: np.ndarray, name: str) -> np.ndarray:
        a = np.asarray(v, dtype=float)
        if a.shape != (2,):
            raise ArmModelError(f'{name} must have shape (2,), got {a.shape}')
        return a

    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """Tool position (x, y) in base_link [m] at joint angles ``q`` [rad] (eqs 4.2, 4.3)."""
        q = self._vec(q, 'q')
        # The tool frame only (the same product oMi * placement as framesForwardKinematics'
        # update of every frame, without reading data.oMf through its Python proxy).
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q)
        return pin.updateFramePlacement(model, data, self.tool_id).translation[:2].copy()

    def tool_angle(self, q: np.ndarray) -> float:
        """Orientation of the tool frame in base_link [rad]: theta1 + theta2."""
        q = self._vec(q, 'q')
        return float(q[0] + q[1])

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Linear Jacobian of the tool point, base_link axes, 2x2 [m/rad] (eq 4.4)."""
        q = self._vec(q, 'q')
        # Pinocchio returns a new 6 x 2 array per call: its first two rows, a C-contiguous view
        # of it, are the caller's own (no copy needed).
        return pin.computeFrameJacobian(self.model, self.data, q, self.tool_id, _LWA)[:2]

    def jacobian_dot_times_qdot(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """``J_dot(q, dq) dq``: tool acceleration at zero joint acceleration [m/s^2]."""
        q, dq = self._vec(q, 'q'), self._vec(dq, 'dq')
        pin.forwardKinematics(self.model, self.data, q, dq, _ZERO_ACCELERATION)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.tool_id, _LWA)
        return acc.linear[:2].copy()

    def tool_velocity(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Tool velocity ``J(q) dq`` in base_link [m/s] (eq 3.13)."""
        return self.jacobian(q) @ self._vec(dq, 'dq')

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix ``I(theta)`` [kg m^2] (eq 4.5, symmetric form)."""
        q = self._vec(q, 'q')
        # crba fills the upper triangle; mirrored as np.triu(m) + np.triu(m, 1).T, whose sums
        # with 0.0 are kept (a -0.0 becomes 0.0 there too), without its temporaries, in the
        # array crba returns (a new one per call).
        m = pin.crba(self.model, self.data, q)
        (a, b), (_, d) = m.tolist()
        m[0, 0], m[0, 1], m[1, 0], m[1, 1] = a + 0.0, b + 0.0, 0.0 + b, d + 0.0
        return m

    def nonlinear_effects(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis and centrifugal torques ``N(theta, theta_d)`` [Nm] (eq 4.6; no gravity)."""
        q, dq = self._vec(q, 'q'), self._vec(dq, 'dq')
        return pin.nonLinearEffects(self.model, self.data, q, dq)  # a new array per call

    def forward_dynamics(
        self,
        q: np.ndarray,
        dq: np.ndarray,
        tau: np.ndarray,
        f_tool: np.ndarray | None = None,
    ) -> np.ndarray:
        """Joint acceleration [rad/s^2] from the articulated-body algorithm (ABA).

        Args:
            q: joint angles [rad].
            dq: joint velocities [rad/s].
            tau: joint torques [Nm] (motor torque minus friction).
            f_tool: external force on the tool point, base_link (x, y) [N].
        """
        q, dq, tau = self._vec(q, 'q'), self._vec(dq, 'dq'), self._vec(tau, 'tau')
        if f_tool is not None:
            tau = tau + self.jacobian(q).T @ self._vec(f_tool, 'f_tool')
        return pin.aba(self.model, self.data, q, dq, tau)  # a new array per call

    def integrate(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Configuration reached from ``q`` by the displacement ``v`` [rad] (pin.integrate)."""
        return pin.integrate(self.model, self._vec(q, 'q'), self._vec(v, 'v'))

    def cartesian_inertia(self, q: np.ndarray) -> np.ndarray:
        """Apparent inertia of the tool point in base_link ``(J I^-1 J^T)^-1`` [kg] (2x2).

        Raises:
            ArmModelError: at a kinematic singularity, where the Cartesian inertia is unbounded.
        """
        jac = self.jacobian(q)
        lam_inv = jac @ np.linalg.solve(self.mass_matrix(q), jac.T)
        if np.linalg.cond(lam_inv) > 1e12:
            raise ArmModelError(f'Cartesian inertia is unbounded at the singular q = {q}')
        return np.linalg.inv(lam_inv)

    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """Kinetic energy of the arm [J]."""
        dq = self._vec(dq, 'dq')
        return float(0.5 * dq @ self.mass_matrix(q) @ dq)

    def inverse_kinematics(self, x: np.ndarray, elbow: int = 1) -> np.ndarray:
        """Joint angles [rad] that put the tool at ``x`` [m] (closed form).

        Args:
            x: tool position (x, y) in base_link [m].
            elbow: +1 for theta2 > 0 (elbow one way), -1 for theta2 < 0.

        Raises:
            ArmModelError: if ``x`` is outside the annulus the arm can reach.
        """
        x = self._vec(x, 'x')
        l1, l2 = self.link_lengths
        r2 = float(x @ x)
        c2 = (r2 - l1**2 - l2**2) / (2 * l1 * l2)
        if not -1.0 <= c2 <= 1.0:
            raise ArmModelError(
                f'{x.tolist()} m is out of reach: the distance from the base must lie in '
                f'[{abs(l1 - l2):.4f}, {l1 + l2:.4f}] m'
            )
        s2 = (1 if elbow >= 0 else -1) * np.sqrt(max(0.0, 1.0 - c2**2))
        q2 = np.arctan2(s2, c2)
        q1 = np.arctan2(x[1], x[0]) - np.arctan2(l2 * s2, l1 + l2 * c2)
        return np.array([q1, q2])
