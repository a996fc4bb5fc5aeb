"""Rigid-body model of one arm (Pinocchio): kinematics, Jacobians and dynamics terms.

Frames: ``base`` is the URDF root (``panda_link0``), ``ee`` is the chosen end-effector
frame (``panda_hand_tcp`` by default). Two Jacobian conventions are exposed:

- ``J_ee`` (Pinocchio ``LOCAL``): maps ``dq`` [rad/s] to the ee twist ``[v, w]`` expressed
  in the ee frame [m/s, rad/s];
- ``J_world`` (Pinocchio ``LOCAL_WORLD_ALIGNED``): the velocity of the ee origin and the
  angular velocity, both expressed in base-frame axes.

Finger joints (and any other joints named in ``locked_joints``) are locked at a fixed
position with ``pinocchio.buildReducedModel``, so that the reduced model's inertia and
gravity include the fingers at their actual opening.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from fsm_handover.errors import ConfigError

from ._records import fast_constructor
from ._validate import as_vector, positive

PANDA_FINGER_JOINTS: tuple[str, ...] = ("panda_finger_joint1", "panda_finger_joint2")
DEFAULT_FINGER_OPENING_M = 0.08

_LOCAL = pin.ReferenceFrame.LOCAL
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_REFERENCES = {"local": _LOCAL, "local_world_aligned": _LWA}


@dataclass(frozen=True, slots=True)
class ModelTerms:
    """Kinematics and dynamics of the arm at one state ``(q, dq)``, computed in one pass.

    ``T_base_ee``: pose of the ee in the base frame (4, 4) [m];
    ``J_ee``: ee Jacobian in the ee frame (LOCAL) (6, n) [m/rad, 1];
    ``J_world``: ee Jacobian in base-aligned axes (LOCAL_WORLD_ALIGNED) (6, n);
    ``M``: joint-space inertia matrix (n, n) [kg m^2], symmetric;
    ``C``: Coriolis/centrifugal matrix (n, n) [Nm s/rad], with ``dM/dt = C + C^T``;
    ``g``: gravity torques (n,) [Nm].
    """

    T_base_ee: np.ndarray
    J_ee: np.ndarray
    J_world: np.ndarray
    M: np.ndarray
    C: np.ndarray
    g: np.ndarray


_make_terms = fast_constructor(ModelTerms)


class RobotModel:
    """Pinocchio model of an arm with some joints (the fingers) locked.

    Args:
        urdf_path: path of the URDF file (meshes are not loaded; only kinematics and
            inertias are read).
        ee_frame: name of the end-effector frame.
        locked_joints: joint name -> locked position [rad or m]. ``None`` locks every
            joint of ``finger_joints`` found in the URDF at half of
            ``DEFAULT_FINGER_OPENING_M`` (0.04 m each, gripper open).
        finger_joints: the prismatic finger joints that :meth:`set_finger_opening` sets,
            each at half of the opening width.
        gravity_mps2: gravity vector in the base frame [m/s^2], shape (3,).
    """

    def __init__(
        self,
        urdf_path: str | os.PathLike[str],
        ee_frame: str = "panda_hand_tcp",
        locked_joints: Mapping[str, float] | None = None,
        *,
        finger_joints: tuple[str, ...] = PANDA_FINGER_JOINTS,
        gravity_mps2: tuple[float, float, float] = (0.0, 0.0, -9.81),
    ) -> None:
        path = os.fspath(urdf_path)
        if not os.path.isfile(path):
            raise ConfigError(f"URDF file not found: {path}", key="urdf_path")
        try:
            full = pin.buildModelFromUrdf(path)
        except (RuntimeError, ValueError) as exc:
            raise ConfigError(f"cannot parse URDF {path}: {exc}", key="urdf_path") from exc
        self._urdf_path = path
        self._full = full
        self._gravity = as_vector(gravity_mps2, 3, "gravity_mps2")
        full_joints = [full.names[i] for i in range(1, full.njoints)]
        self._finger_joints = tuple(j for j in finger_joints if full.existJointName(j))
        if locked_joints is None:
            half = 0.5 * DEFAULT_FINGER_OPENING_M
            locked = {j: half for j in self._finger_joints}
        else:
            locked = {str(k): float(v) for k, v in dict(locked_joints).items()}
        for name, value in locked.items():
            if not full.existJointName(name):
                raise ConfigError(
                    f"cannot lock unknown joint '{name}'; joints: {', '.join(full_joints)}",
                    key="locked_joints",
                )
            jid = full.getJointId(name)
            if full.joints[jid].nq != 1:
                raise ConfigError(f"joint '{name}' is not a 1-DoF joint", key="locked_joints")
            iq = full.joints[jid].idx_q
            lo, hi = full.lowerPositionLimit[iq], full.upperPositionLimit[iq]
            if not (lo - 1e-9 <= value <= hi + 1e-9):
                raise ConfigError(
                    f"locked position {value} of '{name}' is outside its limits [{lo}, {hi}]",
                    key="locked_joints",
                )
        self._locked = locked
        self._ee_name = ee_frame
        if not full.existFrame(ee_frame):
            names = [f.name for f in full.frames]
            raise ConfigError(
                f"frame '{ee_frame}' not found in {path}; valid frames: {', '.join(names)}",
                key="ee_frame",
            )
        self._payload: pin.Inertia | None = None
        self._build()

    # ------------------------------------------------------------------ building
    def _build(self) -> None:
        full = self._full
        q_full = pin.neutral(full)
        lock_ids = []
        for name, value in self._locked.items():
            jid = full.getJointId(name)
            q_full[full.joints[jid].idx_q] = value
            lock_ids.append(jid)
        model = pin.buildReducedModel(full, sorted(lock_ids), q_full) if lock_ids else full.copy()
        model.gravity = pin.Motion(self._gravity, np.zeros(3))
        self._fid = model.getFrameId(self._ee_name)
        self._ee_joint = model.frames[self._fid].parentJoint
        self._ee_inertia0 = pin.Inertia(model.inertias[self._ee_joint])
        if self._payload is not None:
            placement = model.frames[self._fid].placement
            model.inertias[self._ee_joint] = self._ee_inertia0 + placement.act(self._payload)
        self._model = model
        self._data = model.createData()
        self._nq = model.nq
        self._nv = model.nv
        self._q_shape = (model.nq,)
        self._v_shape = (model.nv,)

    def set_finger_opening(self, width_m: float) -> None:
        """Re-lock the finger joints at an opening ``width_m`` [m] (each finger at half)."""
        if not self._finger_joints:
            raise ConfigError("this model has no finger joints to set", key="finger_joints")
        width = positive(width_m, "width_m", allow_zero=True)
        for name in self._finger_joints:
            iq = self._full.joints[self._full.getJointId(name)].idx_q
            hi = self._full.upperPositionLimit[iq]
            if 0.5 * width > hi + 1e-9:
                raise ConfigError(
                    f"opening {width} m exceeds the finger range [0, {2 * hi}] m", key="width_m"
                )
            self._locked[name] = min(0.5 * width, hi)
        self._build()

    def set_payload(
        self,
        mass_kg: float,
        p_ee_com_m: np.ndarray | tuple[float, float, float] = (0.0, 0.0, 0.0),
        I_com_kgm2: np.ndarray | None = None,
    ) -> None:
        """Attach a rigid payload to the ee frame (e.g. a grasped shaft); ``mass_kg=0`` removes it.

        ``mass_kg``: payload mass [kg]; ``p_ee_com_m``: its centre of mass in the ee frame
        [m], shape (3,); ``I_com_kgm2``: its rotational inertia about the centre of mass,
        in ee axes [kg m^2], shape (3, 3) (default: a point mass).
        """
        mass = positive(mass_kg, "mass_kg", allow_zero=True)
        com = as_vector(p_ee_com_m, 3, "p_ee_com_m")
        inertia = np.zeros((3, 3)) if I_com_kgm2 is None else np.array(I_com_kgm2, dtype=float)
        if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T):
            raise ConfigError("expected a symmetric 3x3 inertia", key="I_com_kgm2")
        self._payload = None if mass == 0.0 else pin.Inertia(mass, com, inertia)
        self._build()

    # ------------------------------------------------------------------ properties
    @property
    def nq(self) -> int:
        """Number of configuration variables of the reduced model."""
        return self._nq

    @property
    def nv(self) -> int:
        """Number of velocity variables (joints) of the reduced model."""
        return self._nv

    @property
    def urdf_path(self) -> str:
        """The URDF this model was built from."""
        return self._urdf_path

    @property
    def ee_frame(self) -> str:
        """Name of the end-effector frame."""
        return self._ee_name

    @property
    def locked_joints(self) -> dict[str, float]:
        """Joint name -> locked position [rad or m] (a copy)."""
        return dict(self._locked)

    @property
    def finger_opening_m(self) -> float | None:
        """Finger opening [m] (sum of the locked finger positions); ``None`` without fingers."""
        if not self._finger_joints:
            return None
        return float(sum(self._locked[j] for j in self._finger_joints))

    @property
    def joint_names(self) -> list[str]:
        """Names of the active (unlocked) joints, in q order."""
        return [self._model.names[i] for i in range(1, self._model.njoints)]

    @property
    def frame_names(self) -> list[str]:
        """Names of all frames of the reduced model."""
        return [f.name for f in self._model.frames]

    @property
    def q_min_rad(self) -> np.ndarray:
        """Lower joint position limits from the URDF [rad], shape (n,)."""
        return self._model.lowerPositionLimit.copy()

    @property
    def q_max_rad(self) -> np.ndarray:
        """Upper joint position limits from the URDF [rad], shape (n,)."""
        return self._model.upperPositionLimit.copy()

    @property
    def dq_max_radps(self) -> np.ndarray:
        """Joint velocity limits from the URDF [rad/s], shape (n,)."""
        return self._model.velocityLimit.copy()

    @property
    def tau_max_Nm(self) -> np.ndarray:
        """Joint torque limits from the URDF [Nm], shape (n,)."""
        return self._model.effortLimit.copy()

    @property
    def pin_model(self) -> pin.Model:
        """The reduced Pinocchio model (do not modify)."""
        return self._model

    @property
    def pin_data(self) -> pin.Data:
        """The Pinocchio data used by this object's methods (overwritten on every call)."""
        return self._data

    # ------------------------------------------------------------------ checks
    def _q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != self._q_shape:
            raise ConfigError(f"expected q of shape {self._q_shape}, got {q.shape}", key="q")
        return q

    def _v(self, dq: np.ndarray, name: str = "dq") -> np.ndarray:
        dq = np.asarray(dq, dtype=float)
        if dq.shape != self._v_shape:
            raise ConfigError(f"expected {name} of shape {self._v_shape}, got {dq.shape}", key=name)
        return dq

    # ------------------------------------------------------------------ kinematics
    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_base_ee`` (4, 4) at joint positions ``q`` [rad]."""
        m, d = self._model, self._data
        pin.forwardKinematics(m, d, self._q(q))
        return pin.updateFramePlacement(m, d, self._fid).homogeneous

    def fk_frame(self, q: np.ndarray, frame: str) -> np.ndarray:
        """``T_base_<frame>`` (4, 4) of any frame at joint positions ``q`` [rad]."""
        m, d = self._model, self._data
        if not m.existFrame(frame):
            raise ConfigError(
                f"frame '{frame}' not found; valid frames: {', '.join(self.frame_names)}",
                key="frame",
            )
        pin.forwardKinematics(m, d, self._q(q))
        return pin.updateFramePlacement(m, d, m.getFrameId(frame)).homogeneous

    def jacobian(self, q: np.ndarray, reference: str = "local") -> np.ndarray:
        """ee Jacobian (6, n) at ``q`` [rad].

        ``reference="local"``: twist in the ee frame; ``"local_world_aligned"``: ee-origin
        velocity and angular velocity in base-frame axes.
        """
        ref = _REFERENCES.get(reference)
        if ref is None:
            raise ConfigError(
                f"unknown reference '{reference}'; expected one of {sorted(_REFERENCES)}",
                key="reference",
            )
        return pin.computeFrameJacobian(self._model, self._data, self._q(q), self._fid, ref)

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(T_base_ee (4, 4), J_ee (6, n) LOCAL)`` at ``q`` [rad], in one pass."""
        m, d, fid = self._model, self._data, self._fid
        q = self._q(q)
        pin.computeJointJacobians(m, d, q)
        T = pin.updateFramePlacement(m, d, fid).homogeneous
        return T, pin.getFrameJacobian(m, d, fid, _LOCAL)

    def kinematics_se3(self, q: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
        """Like :meth:`kinematics` but the pose as a ``pinocchio.SE3`` (cheaper to invert).

        On the 1 kHz path: ``q`` [rad] must be a float array of shape (nq,) (checked once
        where it enters the stack, :meth:`AgentController.tick`; not again here).
        """
        m, d, fid = self._model, self._data, self._fid
        pin.computeJointJacobians(m, d, q)
        return pin.updateFramePlacement(m, d, fid), pin.getFrameJacobian(m, d, fid, _LOCAL)

    # ------------------------------------------------------------------ dynamics
    def mass(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q) (n, n) [kg m^2], full and symmetric."""
        return pin.crba(self._model, self._data, self._q(q))

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Coriolis matrix C(q, dq) (n, n) [Nm s/rad] such that dM/dt = C + C^T."""
        return pin.computeCoriolisMatrix(self._model, self._data, self._q(q), self._v(dq))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques g(q) (n,) [Nm]."""
        return pin.computeGeneralizedGravity(self._model, self._data, self._q(q))

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau_Nm: np.ndarray) -> np.ndarray:
        """Joint accelerations [rad/s^2] (n,) under joint torques ``tau_Nm`` [Nm] (ABA)."""
        return pin.aba(self._model, self._data, self._q(q), self._v(dq), self._v(tau_Nm, "tau_Nm"))

    def terms(self, q: np.ndarray, dq: np.ndarray) -> ModelTerms:
        """All dynamics terms (see :class:`ModelTerms`) at ``q`` [rad], ``dq`` [rad/s].

        On the 1 kHz path: ``q`` and ``dq`` must be float arrays of shapes (nq,) and (nv,)
        (checked once where the joint state enters the stack, :meth:`AgentController.tick`;
        not again here).
        """
        m, d, fid = self._model, self._data, self._fid
        pin.computeJointJacobians(m, d, q)
        T = pin.updateFramePlacement(m, d, fid).homogeneous
        J_ee = pin.getFrameJacobian(m, d, fid, _LOCAL)
        J_world = pin.getFrameJacobian(m, d, fid, _LWA)
        M = pin.crba(m, d, q)
        C = pin.computeCoriolisMatrix(m, d, q, dq)
        g = pin.computeGeneralizedGravity(m, d, q)
        return _make_terms(T, J_ee, J_world, M, C, g)
