"""Disturbances of what the robot measures: registered scenario blocks.

A disturbance is a block of a scenario (a dataclass: its fields are data,
loaded from YAML) that knows its checks and the Drake system it adds. A
scenario turns one on by giving its block (``disturbances: {force_sensor:
{noise_std_n: [0.5, 0.5]}}``) and leaves it off by leaving it out (or
``null``): no block's field can be given and ignored.
Simulation II puts every block given on the force path, in
:data:`DISTURBANCES` order: the controller, the learner and the phase
estimate see the last one's output, and it is what a run logs and learns as
F_h. The trial loop starts each one's system per trial (its draws from the
seed and the iteration) and resets it with the plant.

A new disturbance: its block class (here or in a file of its own) and one
:data:`DISTURBANCES` line. Simulation II's ``disturbances`` block is made from
the registry (:func:`~scilc_drake.experiments.scenario_blocks.disturbances_block`):
the key is the block's field name, ``disturbances.KEY`` in a scenario file.
"""

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from scilc_drake.experiments.checks import RK3_STABILITY, ScenarioError, check_rate
from scilc_drake.systems.force_sensor import ForceSensor


class Disturbance:
    """What a disturbance block provides (its dataclass adds its own fields; a
    scenario that gives the block has it on, one that leaves it out or gives
    null has it off). Its system has ``start_trial(context, seed, iteration,
    period_s)`` and ``reset(context)``."""

    def validate(self, block: str, dimension: int) -> None:
        """ScenarioError naming ``block.field`` for a bad field."""
        raise NotImplementedError

    def draws_from_seed(self) -> bool:
        """Whether it draws anything from the scenario's seed."""
        raise NotImplementedError

    def rates(self) -> list[float]:
        """The rates (1/s) the integrator must resolve while it is on."""
        raise NotImplementedError

    def add_to(
        self,
        builder: DiagramBuilder,
        name: str,
        dimension: int,
        force: OutputPort,
        force_rate: OutputPort,
    ) -> tuple[LeafSystem, OutputPort, OutputPort]:
        """Add its system on the force path: (system, new force, new force rate)."""
        raise NotImplementedError


@dataclass
class ForceSensorSpec(Disturbance):
    """The force sensor between the human and what the controller and learner see."""

    # white noise, standard deviation per axis (N), and a constant bias (N);
    # empty lists are zero
    noise_std_n: list[float] = field(default_factory=list)
    bias_n: list[float] = field(default_factory=list)
    # sample-and-hold rate (Hz), an optional first-order low-pass (Hz, 0 = none),
    # and the bandwidth of the filtered derivative the controller uses (Hz)
    rate_hz: float = 200.0
    lowpass_hz: float = 0.0
    derivative_hz: float = 20.0

    def validate(self, block: str, dimension: int) -> None:
        for name in ("noise_std_n", "bias_n"):
            values = getattr(self, name)
            if len(values) not in (0, dimension) or not np.all(np.isfinite(values)):
                raise ScenarioError(
                    f"{block}.{name} needs {dimension} finite entries (or none)"
                )
        if any(v < 0 for v in self.noise_std_n):
            raise ScenarioError(f"{block}.noise_std_n must be >= 0")
        for name in ("rate_hz", "derivative_hz", "lowpass_hz"):
            check_rate(
                f"{block}.{name}", getattr(self, name), name == "lowpass_hz", "Hz"
            )

    def draws_from_seed(self) -> bool:
        return any(self.noise_std_n)

    def rates(self) -> list[float]:
        # its sampling counts as a rate too (a step per sample at most)
        return [
            RK3_STABILITY * self.rate_hz,
            2 * np.pi * self.derivative_hz,
            2 * np.pi * self.lowpass_hz,
        ]

    def add_to(self, builder, name, dimension, force, force_rate):
        sensor = builder.AddNamedSystem(
            name,
            ForceSensor(
                dimension,
                self.noise_std_n or 0.0,
                self.bias_n or 0.0,
                self.rate_hz,
                self.lowpass_hz,
                self.derivative_hz,
            ),
        )
        builder.Connect(force, sensor.GetInputPort("interaction_force"))
        return (
            sensor,
            sensor.GetOutputPort("measured_force"),
            sensor.GetOutputPort("measured_force_rate"),
        )


# scenario field name -> the block's class
DISTURBANCES: dict[str, type[Disturbance]] = {"force_sensor": ForceSensorSpec}
