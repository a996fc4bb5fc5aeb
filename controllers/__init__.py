"""Controllers: robot model (Pinocchio), momentum observer, QP CLIK, admittance with a
selection matrix, joint impedance, min-jerk trajectories, and their per-robot composition.

Importing this package registers the plugins: observer ``momentum``, ik ``clik_qp``,
admittance ``ode`` and ``qp``, controller ``joint_impedance`` and ``agent``.
"""

from ._validate import as_selection
from .admittance import (
    Admittance,
    AdmittanceOutput,
    giver_selection,
    rpy_matrix,
    rpy_rate_matrix,
)
from .admittance_qp import AdmittanceQP, AdmittanceQPOutput
from .agent_controller import (
    AgentController,
    ControllerStatus,
    MotionGoal,
)
from .assets_path import erd_robot_path, erd_share_dir, panda_urdf_path
from .clik_qp import ClikOutput, ClikQP, RigidAxes, ee_twist, pose_error_ee
from .joint_impedance import ImpedanceOutput, JointImpedance
from .momentum_observer import MomentumObserver, ObserverOutput, deadzone
from .robot_model import ModelTerms, RobotModel
from .trajectory import MinJerkSE3, TrajectorySample, min_jerk

__all__ = [
    "Admittance",
    "AdmittanceOutput",
    "AdmittanceQP",
    "AdmittanceQPOutput",
    "AgentController",
    "ClikOutput",
    "ClikQP",
    "ControllerStatus",
    "ImpedanceOutput",
    "JointImpedance",
    "MinJerkSE3",
    "ModelTerms",
    "MomentumObserver",
    "MotionGoal",
    "ObserverOutput",
    "RigidAxes",
    "RobotModel",
    "TrajectorySample",
    "as_selection",
    "deadzone",
    "ee_twist",
    "erd_robot_path",
    "erd_share_dir",
    "giver_selection",
    "min_jerk",
    "panda_urdf_path",
    "pose_error_ee",
    "rpy_matrix",
    "rpy_rate_matrix",
]
