"""Shared fixtures for the controller tests: the Panda model and a pure-Pinocchio arm."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fsm_handover.controllers import RobotModel, panda_urdf_path

Q_HOME = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])


@pytest.fixture(scope="session")
def model() -> RobotModel:
    """The Panda (example-robot-data URDF), fingers locked open."""
    return RobotModel(panda_urdf_path())


@pytest.fixture
def q_home() -> np.ndarray:
    """The Panda's 'ready' configuration [rad]."""
    return Q_HOME.copy()


class PinArm:
    """A simulated arm: Pinocchio forward dynamics (ABA), semi-implicit Euler at ``dt_s``.

    ``step(tau_Nm, wrench_world)`` applies the joint torques plus ``J_world^T wrench`` (a
    wrench at the ee origin, base axes, exerted on the robot) over one period.
    """

    def __init__(self, model: RobotModel, q0: np.ndarray, dt_s: float = 0.001) -> None:
        self.pm = model.pin_model
        self.pd = self.pm.createData()
        self.fid = self.pm.getFrameId(model.ee_frame)
        self.dt = dt_s
        self.q = np.array(q0, dtype=float)
        self.dq = np.zeros_like(self.q)

    def J_world(self) -> np.ndarray:
        return pin.computeFrameJacobian(
            self.pm, self.pd, self.q, self.fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        )

    def R_base_ee(self) -> np.ndarray:
        pin.framesForwardKinematics(self.pm, self.pd, self.q)
        return self.pd.oMf[self.fid].rotation.copy()

    def step(self, tau_Nm: np.ndarray, wrench_world: np.ndarray | None = None) -> None:
        tau = np.array(tau_Nm, dtype=float)
        if wrench_world is not None:
            tau = tau + self.J_world().T @ wrench_world
        ddq = pin.aba(self.pm, self.pd, self.q, self.dq, tau)
        self.dq = self.dq + self.dt * ddq
        self.q = self.q + self.dt * self.dq


@pytest.fixture
def pin_arm():
    """Factory of :class:`PinArm` simulations."""
    return PinArm
