"""End-effector kinematics in the task space, and the bundled paper arm.

The paper works in its X-Y plane. Here that plane is Drake's world x-z plane, a
vertical plane (gravity along -z): a paper vector [X, Y] is the world vector
[X, 0, Y] (task space ``"xz"``, see :mod:`scilc_drake.core.task_space`). Any other
arm is loaded by :func:`scilc_drake.systems.robot.add_robot`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import Context

from scilc_drake.core.errors import InputError
from scilc_drake.core.task_space import TaskSpace
from scilc_drake.systems.robot import BUNDLED_ARM, RobotSpec, add_robot

PLANE_SLICE = TaskSpace("xz").rows  # rows x and z, the paper's X and Y
DEFAULT_URDF = BUNDLED_ARM
# solve_positions refuses a q whose task Jacobian is worse conditioned than this
MAX_CONDITION = 1e4


def plane_to_world(vector_2d) -> np.ndarray:
    """[X, Y] in the paper's plane -> the world vector [X, 0, Y]."""
    return np.array([vector_2d[0], 0.0, vector_2d[1]])


def add_arm(
    plant: MultibodyPlant,
    urdf_path: Path | str = DEFAULT_URDF,
    base_frame: str = "base",
    end_effector_frame: str = "end_effector",
) -> Frame:
    """Parse an arm into ``plant``, weld its base to the world; returns the EE frame.

    Raises:
        InputError: the URDF is missing, or lacks the named frames.
    """
    spec = RobotSpec(
        model=str(urdf_path),
        base_frame=base_frame,
        end_effector_frame=end_effector_frame,
    )
    return add_robot(plant, spec).end_effector


@dataclass
class ArmKinematics:
    """End-effector kinematics in the task space, on a scratch plant context.

    Args:
        plant: the finalized plant (its model; never its simulation context).
        end_effector: the end-effector frame.
        task_space: the task's world axes (the paper's x-z plane by default).
        offset_m: the point P the human holds, fixed in the end-effector frame
            (its origin by default).
    """

    plant: MultibodyPlant
    end_effector: Frame
    task_space: TaskSpace = field(default_factory=TaskSpace)
    offset_m: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.scratch_context = self.plant.CreateDefaultContext()
        self._world = self.plant.world_frame()
        self._origin = (
            np.zeros(3) if self.offset_m is None else np.asarray(self.offset_m, float)
        )
        self._rows = self.task_space.rows
        # The end-effector point, velocities v, expressed and measured in world.
        self._point_in_world = (
            JacobianWrtVariable.kV,
            self.end_effector,
            self._origin,
            self._world,
            self._world,
        )
        self._num_positions = self.plant.num_positions()
        self._motion_key: bytes | None = None
        self._context_key: bytes | None = None  # the state the scratch context holds
        self._motion: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def motion(self, state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(X, J, Xdot) at plant state ``state``; leaves the scratch context there.

        Memoised on the state's bytes: the human and the controller share one
        ArmKinematics and ask for the same state at every integrator stage, so
        the kinematics is computed once. A pure function of ``state``: nothing
        that a simulation could see depends on what was asked before.
        """
        state = np.asarray(state)
        key = state.tobytes()
        if key != self._motion_key:
            context = self.set_state(state)
            J = self.jacobian(context)
            self._motion = (self.position(context), J, J @ state[self._num_positions :])
            self._motion_key = key
        elif self._context_key != key:
            self.set_state(state)  # callers read further quantities at this state
        return self._motion

    def set_state(self, state: np.ndarray) -> Context:
        state = np.asarray(state)
        self.plant.SetPositionsAndVelocities(self.scratch_context, state)
        self._context_key = state.tobytes()
        return self.scratch_context

    def set_positions(self, positions: np.ndarray) -> Context:
        self.plant.SetPositions(self.scratch_context, positions)
        self._context_key = None
        return self.scratch_context

    def position(self, context: Context) -> np.ndarray:
        """X: the end effector's (point P's) position in the task space (n,)."""
        p_WE = self.plant.CalcPointsPositions(
            context, self.end_effector, self._origin, self._world
        )
        return p_WE[self._rows, 0]

    def jacobian(self, context: Context) -> np.ndarray:
        """J with Xdot = J v (n x nv), from JacobianWrtVariable.kV."""
        J_WE = self.plant.CalcJacobianTranslationalVelocity(
            context, *self._point_in_world
        )
        return J_WE[self._rows]

    def bias_acceleration(self, context: Context) -> np.ndarray:
        """Jdot v in the task space (n,)."""
        a_WE = self.plant.CalcBiasTranslationalAcceleration(
            context, *self._point_in_world
        )
        return a_WE[self._rows, 0]

    def solve_positions(
        self,
        target_m,
        initial_guess,
        tolerance_m: float = 1e-12,
        max_steps: int = 100,
        max_condition: float = MAX_CONDITION,
    ) -> np.ndarray:
        """q with X(q) = target, by Newton's method from ``initial_guess``.

        The guess picks the branch (elbow up or down). A q where the task
        Jacobian loses rank (condition number above ``max_condition``: the
        target at the arm's base, at full stretch) is refused: the impedance
        controller cannot move the arm from there.

        Raises:
            InputError: the target is out of reach (no convergence), or only
                reached at a singular configuration.
        """
        target = np.asarray(target_m, dtype=float)
        q = np.array(initial_guess, dtype=float)
        for _ in range(max_steps):
            context = self.set_positions(q)
            residual = target - self.position(context)
            J = self.jacobian(context)
            if np.linalg.norm(residual) < tolerance_m:
                singular_values = np.linalg.svd(J, compute_uv=False)
                rank_needed = min(J.shape)
                smallest = singular_values[rank_needed - 1]
                if smallest <= singular_values[0] / max_condition:
                    condition = singular_values[0] / smallest if smallest else np.inf
                    raise InputError(
                        f"the arm reaches {np.round(target, 6).tolist()} m only at a "
                        f"singular configuration (the task Jacobian's condition "
                        f"number {condition:.3g} > {max_condition:g}): move the point "
                        "away from the arm's base and its reach"
                    )
                return q
            q = q + np.linalg.lstsq(J, residual, rcond=None)[0]
        raise InputError(f"the arm cannot reach {target.tolist()} m")
