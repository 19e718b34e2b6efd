"""Disturbances as registered scenario blocks (experiments.disturbances): a
block's checks, seed use and rates reach the scenario, its system the diagram."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.primitives import Gain

from scilc_drake.experiments import disturbances
from scilc_drake.experiments.disturbances import DISTURBANCES, Disturbance
from scilc_drake.experiments.scenario_blocks import disturbances_block
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenarios import (
    ForceSensorSpec,
    ScenarioError,
    Sim2Settings,
)
from scilc_drake.experiments.sim2 import build_sim2_diagram


class _Scaled(Gain):
    """A Gain with the trial hooks a disturbance's system has."""

    def start_trial(self, context, seed, iteration, period_s):
        pass

    def reset(self, context):
        pass


@dataclasses.dataclass
class ForceScale(Disturbance):
    """A disturbance added by a user: the sensor reads ``factor`` times F_h."""

    factor: float = 2.0

    def validate(self, block, dimension):
        if not self.factor > 0:
            raise ScenarioError(f"{block}.factor must be > 0")

    def draws_from_seed(self):
        return False

    def rates(self):
        return []

    def add_to(self, builder, name, dimension, force, force_rate):
        scale = builder.AddNamedSystem(name, _Scaled(self.factor, dimension))
        rate = builder.AddNamedSystem(name + "_rate", _Scaled(self.factor, dimension))
        builder.Connect(force, scale.get_input_port())
        builder.Connect(force_rate, rate.get_input_port())
        return scale, scale.get_output_port(), rate.get_output_port()


# a registry with the user's block after the sensor: its scenario's
# disturbances block has both (what one DISTURBANCES line gives the shipped one)
ScaledDisturbances = disturbances_block({**DISTURBANCES, "force_scale": ForceScale})


@dataclasses.dataclass
class ScaledScenario(Sim2Settings):
    disturbances: ScaledDisturbances = dataclasses.field(
        default_factory=ScaledDisturbances
    )


def test_a_registered_block_is_wired_checked_and_seedless():
    settings = with_fields(
        ScaledScenario(iterations=1),
        {"disturbances.force_scale": ForceScale()},
    )
    settings.validate()
    assert not settings.uses_seed()  # Table I, nothing random
    parts = build_sim2_diagram(settings)
    assert set(parts.disturbances) == {"force_scale"}
    context = parts.diagram.CreateDefaultContext()
    plant_context = parts.plant.GetMyMutableContextFromRoot(context)
    parts.plant.SetPositions(plant_context, [1.4, -2.8])
    exact = parts.human.GetOutputPort("interaction_force").Eval(
        parts.human.GetMyContextFromRoot(context)
    )
    seen = parts.controller.GetInputPort("interaction_force").Eval(
        parts.controller.GetMyContextFromRoot(context)
    )
    assert np.abs(exact).max() > 0
    np.testing.assert_allclose(seen, 2.0 * exact, rtol=1e-12)
    settings.disturbances.force_scale.factor = -1.0
    with pytest.raises(
        ScenarioError, match="disturbances.force_scale.factor must be > 0"
    ):
        settings.validate()
    # off (not given), it has no fields to set (like every block)
    assert ScaledScenario().disturbances.force_scale is None
    with pytest.raises(ScenarioError, match="disturbances.force_scale is off"):
        with_fields(ScaledScenario(), {"disturbances.force_scale.factor": 3.0})
    on = with_fields(ScaledScenario(), {"disturbances.force_scale.enabled": True})
    assert on.disturbances.force_scale == ForceScale()


def test_the_force_sensor_is_the_registered_block():
    assert DISTURBANCES == {"force_sensor": ForceSensorSpec}
    assert disturbances.ForceSensorSpec is ForceSensorSpec
    noisy = with_fields(
        Sim2Settings(),
        force_sensor=ForceSensorSpec(noise_std_n=[0.01, 0.01]),
    )
    assert noisy.uses_seed() and not Sim2Settings().uses_seed()
    # the sensor's sampling bounds the integrator's step: RK3's 2.5 / rate
    fast = with_fields(Sim2Settings(), force_sensor=ForceSensorSpec(rate_hz=1e4))
    assert fast.fastest_rate() == pytest.approx(2.5e4)
    assert Sim2Settings().fastest_rate() == pytest.approx(100.0)  # Lambda(0)
