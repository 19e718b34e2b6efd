"""Period knowledge as strategies (experiments.period_knowledge): each kind owns
its playback, its wiring and what it reads of the scenario."""

import dataclasses
from typing import ClassVar

import numpy as np
import pytest

from scilc_drake.experiments import period_knowledge
from scilc_drake.experiments.period_knowledge import (
    PERIOD_KNOWLEDGE,
    Online,
    Oracle,
    Predicted,
)
from scilc_drake.experiments.scenarios import ScenarioError, Sim1Settings, with_fields
from scilc_drake.experiments.sim1 import build_sim1_diagram


def test_predicted_periods_by_hand():
    periods = [10.0, 9.5, 10.4, 9.0]
    last = with_fields(
        Sim1Settings(), period_knowledge="predicted", period_predictor="last"
    )
    mean = with_fields(
        Sim1Settings(), period_knowledge="predicted", period_predictor="mean"
    )
    np.testing.assert_allclose(
        last.knowledge().playback_periods(periods, 10.0), [10.0, 10.0, 9.5, 10.4]
    )
    np.testing.assert_allclose(
        mean.knowledge().playback_periods(periods, 10.0),
        [10.0, 10.0, 9.75, (10.0 + 9.5 + 10.4) / 3],
    )
    # Td of the first trial is the scenario's, not a constant
    np.testing.assert_allclose(
        Predicted("last").playback_periods(periods, 7.0), [7.0, 10.0, 9.5, 10.4]
    )
    assert Sim1Settings().knowledge().playback_periods(periods, 10.0) is None


def test_each_kind_is_its_strategy():
    assert type(Sim1Settings().knowledge()) is Oracle
    online = with_fields(
        Sim1Settings(), period_knowledge="online", period_predictor="mean"
    )
    strategy = online.knowledge()
    assert isinstance(strategy, Online) and strategy.online
    assert (
        strategy.predictor == "mean"
        and strategy.estimator == online.period_knowledge.online
    )
    assert not Oracle.online and not Predicted.online
    assert Predicted.uses_predictor and not Oracle.uses_predictor
    with pytest.raises(ValueError, match="period_knowledge.predictor must be one of"):
        Predicted("median")


def _system_names(diagram) -> set[str]:
    return {system.get_name() for system in diagram.GetSystems()}


@pytest.mark.parametrize(
    ("kind", "estimates"), [("oracle", False), ("predicted", False), ("online", True)]
)
def test_only_online_wires_a_phase_estimator(kind, estimates):
    parts = build_sim1_diagram(with_fields(Sim1Settings(), period_knowledge=kind))
    assert ("phase_estimator" in _system_names(parts.diagram)) is estimates
    assert (parts.phase_estimator is not None) is estimates
    assert parts.learner.HasInputPort("phase") is estimates
    if estimates:  # the estimate feeds the learner's phase input
        phase = parts.learner.GetInputPort("phase")
        context = parts.diagram.CreateDefaultContext()
        estimator = parts.phase_estimator
        np.testing.assert_array_equal(
            phase.Eval(parts.learner.GetMyContextFromRoot(context)),
            estimator.GetOutputPort("phase").Eval(
                estimator.GetMyContextFromRoot(context)
            ),
        )


def test_settings_a_kind_does_not_read_are_refused():
    with pytest.raises(
        ScenarioError, match="^period_knowledge.predictor would be ignored"
    ):
        with_fields(
            Sim1Settings(), period_predictor="mean"
        ).validate()  # the oracle predicts nothing
    with pytest.raises(
        ScenarioError, match="^period_knowledge.online.alpha would be ignored"
    ):
        with_fields(
            Sim1Settings(),
            period_knowledge="predicted",
            online_phase=dataclasses.replace(
                Sim1Settings().period_knowledge.online, alpha=0.3
            ),
        ).validate()


@dataclasses.dataclass(frozen=True)
class Late(Predicted):
    """A kind added by a user: it always plays 10 % slower than predicted."""

    name: ClassVar[str] = "late"

    def playback_periods(self, periods_s, desired_period_s):
        return 1.1 * super().playback_periods(periods_s, desired_period_s)


def test_a_kind_added_to_the_registry_is_a_scenarios_choice(monkeypatch):
    monkeypatch.setitem(
        PERIOD_KNOWLEDGE,
        "late",
        lambda block: Late(block.predictor),  # a period_knowledge block
    )
    # the registry line is all it takes: the scenario reads the live registry
    scenario = with_fields(Sim1Settings(), period_knowledge="late", iterations=2)
    scenario.validate()
    np.testing.assert_allclose(
        scenario.knowledge().playback_periods([10.0, 9.0], 10.0), [11.0, 11.0]
    )
    assert period_knowledge.PERIOD_KNOWLEDGE["late"] is not None
