"""The running trial's time warp as a numeric parameter (variation 'warp')."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, NumericParameterIndex

from scilc_drake.core.ilc import TimeWarp, Variation, padded, warp_from_parameter


class WarpedPace:
    """For the LeafSystems that play the task at the trial's pace (the human,
    the paced y_d): the trial's warp coefficients b_k in a numeric parameter,
    set between trials by the trial loop. Call :meth:`declare_warp` in
    ``__init__`` after setting ``_variation`` and ``_desired_period_s``."""

    def declare_warp(self, harmonics: int) -> None:
        self._warp_index = self.DeclareNumericParameter(
            BasicVector(np.zeros(harmonics))
        )

    def warp_ticket(self):
        """The warp parameter's ticket: what is played at the trial's pace
        depends on it (set between trials, it must invalidate the cache)."""
        return self.numeric_parameter_ticket(NumericParameterIndex(self._warp_index))

    def set_warp(self, context: Context, coefficients) -> None:
        """The running trial's warp coefficients b_k (zeros: the uniform pace)."""
        parameter = context.get_mutable_numeric_parameter(self._warp_index)
        parameter.SetFromVector(padded(coefficients, parameter.size()))

    def warp(self, context: Context, period_s: float) -> TimeWarp | None:
        """The running trial's warp, or None (not 'warp', or the uniform pace)."""
        if self._variation is not Variation.WARP:
            return None
        return warp_from_parameter(
            self._desired_period_s,
            period_s,
            context.get_numeric_parameter(self._warp_index).get_value(),
        )
