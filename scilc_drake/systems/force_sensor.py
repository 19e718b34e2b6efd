"""What a force sensor reports of the interaction force: bias, noise, sampling, lag."""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiscreteValues,
    LeafSystem,
)

from scilc_drake.core.errors import InputError

SENSOR_STREAM = 0x5345  # separates the sensor's random stream from the others'


class ForceSensor(LeafSystem):
    """F_meas = hold(F_h + bias + noise), low-passed; and a filtered dF_meas/dt.

    .. pydrake_system::

        name: ForceSensor
        input_ports:
        - interaction_force
        output_ports:
        - measured_force
        - measured_force_rate

    Every 1 / ``rate_hz`` seconds (from t = 0) the sensor samples the true
    force and holds F_h(t_k) + bias + w_k, with w_k white Gaussian noise of
    standard deviation ``noise_std_n`` per axis, drawn per trial from a seeded
    generator (:meth:`start_trial`: the same seed and iteration give the same
    samples). An optional first-order low-pass (``lowpass_hz``) follows. The
    controller's dF_h/dt is a filtered derivative of what the sensor reports,
    dF/dt ~ w_d (F_meas - z), dz/dt = w_d (F_meas - z), w_d = 2 pi
    ``derivative_hz`` (the exact rate of the human system is not measurable).

    Args:
        dimension: n, the task's coordinates.
        noise_std_n: the noise's standard deviation per axis (N), n values.
        bias_n: the constant bias per axis (N), n values.
        rate_hz: the sampling rate (Hz).
        lowpass_hz: the low-pass cutoff (Hz); 0 for none.
        derivative_hz: the filtered derivative's bandwidth (Hz).
    """

    def __init__(
        self,
        dimension: int,
        noise_std_n,
        bias_n,
        rate_hz: float,
        lowpass_hz: float = 0.0,
        derivative_hz: float = 20.0,
    ):
        super().__init__()
        self.dimension = n = dimension
        self.noise_std_n = np.broadcast_to(np.asarray(noise_std_n, float), (n,)).copy()
        self.bias_n = np.broadcast_to(np.asarray(bias_n, float), (n,)).copy()
        for label, value in (("rate_hz", rate_hz), ("derivative_hz", derivative_hz)):
            if not np.isfinite(value) or value <= 0:
                raise InputError(f"sensor {label} must be positive, got {value}")
        if not np.isfinite(lowpass_hz) or lowpass_hz < 0:
            raise InputError(f"sensor lowpass_hz must be >= 0, got {lowpass_hz}")
        if np.any(self.noise_std_n < 0) or not np.all(np.isfinite(self.noise_std_n)):
            raise InputError("sensor noise_std_n must be finite and >= 0")
        self.rate_hz = float(rate_hz)
        self._lowpass = 2 * np.pi * lowpass_hz
        self._derivative = 2 * np.pi * derivative_hz
        self._force_port = self.DeclareVectorInputPort("interaction_force", n)
        self._held_index = self.DeclareDiscreteState(n)
        # the trial's noise samples (K, n): a parameter, set between trials
        self._noise_index = self.DeclareAbstractParameter(
            AbstractValue.Make(np.zeros((1, n)))
        )
        # continuous state: [low-pass y (n, if any); derivative filter z (n)]
        self._filters = (2 if self._lowpass else 1) * n
        self.DeclareContinuousState(self._filters)
        self.DeclarePeriodicDiscreteUpdateEvent(1.0 / self.rate_hz, 0.0, self._sample)
        self.DeclareInitializationDiscreteUpdateEvent(self._sample)
        self.DeclareVectorOutputPort(
            "measured_force",
            n,
            lambda context, output: output.SetFromVector(self._measured(context)),
            {self.all_state_ticket()},
        )
        self.DeclareVectorOutputPort(
            "measured_force_rate",
            n,
            self._calc_rate,
            {self.all_state_ticket()},
        )

    def start_trial(self, context: Context, seed: int, iteration: int, period_s: float):
        """Draw the trial's noise samples (seed and iteration fix them)."""
        count = int(np.ceil(period_s * self.rate_hz)) + 2
        draws = np.random.default_rng([SENSOR_STREAM, seed, iteration]).normal(
            size=(count, self.dimension)
        )
        context.get_mutable_abstract_parameter(self._noise_index).set_value(
            draws * self.noise_std_n
        )

    def reset(self, context: Context) -> None:
        """Filters at the bias (the reading of zero force): no start transient."""
        context.SetContinuousState(
            np.tile(self.bias_n, self._filters // self.dimension)
        )

    def noise(self, context: Context) -> np.ndarray:
        return context.get_abstract_parameter(self._noise_index).get_value()

    def _sample(self, context: Context, discrete_state: DiscreteValues) -> None:
        noise = self.noise(context)
        k = min(int(round(context.get_time() * self.rate_hz)), len(noise) - 1)
        held = self._force_port.Eval(context) + self.bias_n + noise[k]
        discrete_state.set_value(self._held_index, held)

    def _measured(self, context: Context) -> np.ndarray:
        if self._lowpass:
            return context.get_continuous_state_vector().CopyToVector()[
                : self.dimension
            ]
        return context.get_discrete_state(self._held_index).get_value()

    def _calc_rate(self, context: Context, output: BasicVector) -> None:
        z = context.get_continuous_state_vector().CopyToVector()[-self.dimension :]
        output.SetFromVector(self._derivative * (self._measured(context) - z))

    def DoCalcTimeDerivatives(self, context: Context, derivatives) -> None:
        state = context.get_continuous_state_vector().CopyToVector()
        n = self.dimension
        held = context.get_discrete_state(self._held_index).get_value()
        measured = state[:n] if self._lowpass else held
        z = state[-n:]
        rates = [self._derivative * (measured - z)]
        if self._lowpass:
            rates.insert(0, self._lowpass * (held - state[:n]))
        derivatives.get_mutable_vector().SetFromVector(np.concatenate(rates))
