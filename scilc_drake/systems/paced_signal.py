"""A desired task signal played at the running trial's pace."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from scilc_drake.core.ilc import Variation
from scilc_drake.systems.warped_pace import WarpedPace


class PacedSignal(WarpedPace, LeafSystem):
    """Outputs y_d of the task at the trial's pace: y_d(Td t / T_i) or y_d(t).

    .. pydrake_system::

        name: PacedSignal
        input_ports:
        - trial_period
        output_ports:
        - desired

    Args:
        task_signal: y_d(task_time) -> array of size ``size`` (NumPy, vectorised
            or not).
        size: the signal's dimension.
        desired_period_s: Td.
        variation: ``Variation.SPEED`` plays the task in T_i seconds;
            ``Variation.TRUNCATION`` keeps its pace; ``Variation.WARP`` follows
            the trial's warp (a numeric parameter, :meth:`set_warp`).
        warp_harmonics: K, the number of warp coefficients (``WARP`` only).
    """

    def __init__(
        self,
        task_signal: Callable[[float], np.ndarray],
        size: int,
        desired_period_s: float,
        variation: Variation,
        warp_harmonics: int = 3,
    ):
        super().__init__()
        self._task_signal = task_signal
        self._desired_period_s = desired_period_s
        self._variation = variation
        self.declare_warp(warp_harmonics)  # the trial's warp
        self._trial_period_port = self.DeclareVectorInputPort(
            name="trial_period", size=1
        )
        self.DeclareVectorOutputPort(
            "desired",
            size,
            self._calc_desired,
            {
                self.time_ticket(),
                self._trial_period_port.ticket(),
                self.warp_ticket(),
            },
        )

    def _calc_desired(self, context: Context, output: BasicVector) -> None:
        period_s = self._trial_period_port.Eval(context)[0]
        task_time = self._variation.task_time(
            context.get_time(),
            period_s,
            self._desired_period_s,
            self.warp(context, period_s),
        )
        output.SetFromVector(np.atleast_1d(self._task_signal(task_time)))
