"""Controllers: robot model (Pinocchio), momentum observer, QP CLIK, admittance with a
selection matrix, joint impedance, min-jerk trajectories, and their per-robot composition.

Every inverse kinematics (CLIK, the admittance QP, the human-to-robot reach QP) is a set of
tasks (:class:`FrameTask`, :class:`PositionTask`, :class:`AxisAlignmentTask`,
:class:`PostureTask`, :class:`DampingTask`, each giving an :class:`Objective`) and limits
(:class:`JointLimits`, :class:`DistanceDamper` rows as :class:`Inequalities`) over the one
:meth:`QPSolver.solve`.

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
from .axis_task import AxisAlignmentTask
from .clik_qp import ClikOutput, ClikQP
from .damping_task import DampingTask
from .distance_damper import DistanceDamper, segment_offset
from .frame_task import FrameTask, RigidAxes, ee_twist, pose_error_ee
from .joint_impedance import ImpedanceOutput, JointImpedance
from .joint_limits import JointLimits
from .momentum_observer import MomentumObserver, ObserverOutput, deadzone
from .position_task import PositionTask
from .posture_task import PostureTask
from .qp_solver import Equalities, Inequalities, Objective, QPSolver
from .reach_qp import ReachGoal, ReachOutput, ReachQP
from .robot_model import ModelTerms, RobotModel
from .trajectory import MinJerkSE3, TrajectorySample, min_jerk

__all__ = [
    "Admittance",
    "AdmittanceOutput",
    "AdmittanceQP",
    "AdmittanceQPOutput",
    "AgentController",
    "AxisAlignmentTask",
    "ClikOutput",
    "ClikQP",
    "ControllerStatus",
    "DampingTask",
    "DistanceDamper",
    "Equalities",
    "FrameTask",
    "ImpedanceOutput",
    "Inequalities",
    "JointImpedance",
    "JointLimits",
    "MinJerkSE3",
    "ModelTerms",
    "MomentumObserver",
    "MotionGoal",
    "Objective",
    "ObserverOutput",
    "PositionTask",
    "PostureTask",
    "QPSolver",
    "ReachGoal",
    "ReachOutput",
    "ReachQP",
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
    "segment_offset",
]
