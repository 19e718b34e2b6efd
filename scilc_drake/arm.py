"""The planar arm in a MultibodyPlant: loading, the task plane, a start configuration.

The paper works in its X-Y plane. Here that plane is Drake's world x-z plane, a
vertical plane (gravity along -z): a paper vector [X, Y] is the world vector
[X, 0, Y]. ``PLANE_ROWS`` picks those rows out of a 3-D quantity.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import Context

PLANE_ROWS = (0, 2)  # world x and z are the paper's X and Y
DEFAULT_URDF = Path(__file__).resolve().parent.parent / "urdf" / "two_link_arm.urdf"


def plane_to_world(vector_2d) -> np.ndarray:
    """[X, Y] in the paper's plane -> the world vector [X, 0, Y]."""
    return np.array([vector_2d[0], 0.0, vector_2d[1]])


def add_arm(
    plant: MultibodyPlant,
    urdf_path: Path | str = DEFAULT_URDF,
    base_frame: str = "base",
    end_effector_frame: str = "end_effector",
) -> Frame:
    """Parse the arm into ``plant``, weld its base to the world; returns the EE frame.

    Raises:
        ValueError: the URDF is missing, or lacks the named frames.
    """
    urdf_path = Path(urdf_path)
    if not urdf_path.is_file():
        raise ValueError(f"URDF not found: {urdf_path}")
    (model,) = Parser(plant).AddModels(str(urdf_path))
    for name in (base_frame, end_effector_frame):
        if not plant.HasFrameNamed(name, model):
            raise ValueError(f"URDF {urdf_path} has no frame named {name!r}")
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base_frame, model))
    return plant.GetFrameByName(end_effector_frame, model)


@dataclass
class ArmKinematics:
    """End-effector kinematics in the task plane, on a scratch plant context.

    Args:
        plant: the finalized plant (its model; never its simulation context).
        end_effector: the end-effector frame.
    """

    plant: MultibodyPlant
    end_effector: Frame

    def __post_init__(self) -> None:
        self.scratch_context = self.plant.CreateDefaultContext()
        self._rows = list(PLANE_ROWS)

    def set_state(self, state: np.ndarray) -> Context:
        self.plant.SetPositionsAndVelocities(self.scratch_context, state)
        return self.scratch_context

    def set_positions(self, positions: np.ndarray) -> Context:
        self.plant.SetPositions(self.scratch_context, positions)
        return self.scratch_context

    def position(self, context: Context) -> np.ndarray:
        """X: the end effector's position in the plane (2,)."""
        world = self.plant.world_frame()
        p_WE = self.plant.CalcPointsPositions(
            context, self.end_effector, [0, 0, 0], world
        )
        return p_WE[self._rows, 0]

    def jacobian(self, context: Context) -> np.ndarray:
        """J with Xdot = J v (2 x nv), from JacobianWrtVariable.kV."""
        world = self.plant.world_frame()
        J_WE = self.plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, self.end_effector, [0, 0, 0], world, world
        )
        return J_WE[self._rows]

    def bias_acceleration(self, context: Context) -> np.ndarray:
        """Jdot v in the plane (2,)."""
        world = self.plant.world_frame()
        a_WE = self.plant.CalcBiasTranslationalAcceleration(
            context, JacobianWrtVariable.kV, self.end_effector, [0, 0, 0], world, world
        )
        return a_WE[self._rows, 0]

    def solve_positions(
        self, target_m, initial_guess, tolerance_m: float = 1e-12, max_steps: int = 100
    ) -> np.ndarray:
        """q with X(q) = target, by Newton's method from ``initial_guess``.

        The guess picks the branch (elbow up or down).

        Raises:
            ValueError: the target is out of reach (no convergence).
        """
        target = np.asarray(target_m, dtype=float)
        q = np.array(initial_guess, dtype=float)
        for _ in range(max_steps):
            context = self.set_positions(q)
            residual = target - self.position(context)
            if np.linalg.norm(residual) < tolerance_m:
                return q
            J = self.jacobian(context)
            q = q + np.linalg.lstsq(J, residual, rcond=None)[0]
        raise ValueError(f"the arm cannot reach {target.tolist()} m")
