"""Simulation I's plant: the scalar nonlinear system of eq. (15)."""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Variable, cos, sin
from pydrake.systems.framework import BasicVector, Context, ContinuousState, LeafSystem
from pydrake.systems.primitives import SymbolicVectorSystem


def symbolic_scalar_plant(
    sin_coefficient: float,
    cos_coefficient: float,
    input_gain: float,
    output_gain: float,
) -> SymbolicVectorSystem:
    """The plant of eq. (15) as Drake's C++ ``SymbolicVectorSystem`` (the same
    dynamics as :class:`ScalarNonlinearPlant`, evaluated without Python):
    dx/dt = a sin x + b cos x + B u, y = C x; input ``u0``, output ``y0``."""
    x, u = Variable("x"), Variable("u")
    return SymbolicVectorSystem(
        state=[x],
        input=[u],
        dynamics=[
            sin_coefficient * sin(x) + cos_coefficient * cos(x) + input_gain * u
        ],  # eq. (15)
        output=[output_gain * x],
    )


class ScalarNonlinearPlant(LeafSystem):
    """dx/dt = a sin x + b cos x + B u,  y = C x   (eq. 15, Simulation I).

    .. pydrake_system::

        name: ScalarNonlinearPlant
        input_ports:
        - input
        output_ports:
        - output
        - state

    Args:
        sin_coefficient: a (paper: 0.5).
        cos_coefficient: b (paper: 0.8).
        input_gain: B (paper: 12).
        output_gain: C (paper: 0.05).
        initial_state: x(0) (paper: 0).
    """

    def __init__(
        self,
        sin_coefficient: float = 0.5,
        cos_coefficient: float = 0.8,
        input_gain: float = 12.0,
        output_gain: float = 0.05,
        initial_state: float = 0.0,
    ):
        super().__init__()
        self.sin_coefficient = float(sin_coefficient)
        self.cos_coefficient = float(cos_coefficient)
        self.input_gain = float(input_gain)
        self.output_gain = float(output_gain)
        self.initial_state = float(initial_state)
        self._state_index = self.DeclareContinuousState(
            BasicVector([self.initial_state])
        )
        self._input_port = self.DeclareVectorInputPort(name="input", size=1)
        self.DeclareVectorOutputPort(
            "output", 1, self._calc_output, {self.all_state_ticket()}
        )
        self.DeclareStateOutputPort("state", self._state_index)

    def drift(self, x: np.ndarray | float) -> np.ndarray | float:
        """f(x) = a sin x + b cos x."""
        return self.sin_coefficient * np.sin(x) + self.cos_coefficient * np.cos(x)

    def DoCalcTimeDerivatives(  # noqa: N802 (Drake's name)
        self, context: Context, derivatives: ContinuousState
    ) -> None:
        x = context.get_continuous_state_vector().GetAtIndex(0)
        u = self._input_port.Eval(context)[0]
        derivatives.get_mutable_vector().SetAtIndex(
            0,
            self.drift(x) + self.input_gain * u,  # eq. (15)
        )

    def _calc_output(self, context: Context, output: BasicVector) -> None:
        x = context.get_continuous_state_vector().GetAtIndex(0)
        output.SetAtIndex(0, self.output_gain * x)
