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
    OnlinePhaseSpec,
    Oracle,
    Predicted,
)
from scilc_drake.experiments.scenario_fields import with_fields
from scilc_drake.experiments.scenario_files import parse_scenario
from scilc_drake.experiments.scenarios import ScenarioError, Sim1Settings, dump_scenario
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
    assert strategy is online.period_knowledge  # the variant is the strategy
    assert strategy.predictor == "mean"
    assert not Oracle.online and not Predicted.online
    with pytest.raises(
        ScenarioError,
        match=r"^unknown period_knowledge.predictor 'median'; choose one of last, mean",
    ):
        Predicted("median").validate("period_knowledge", 0.01)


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


def test_settings_a_kind_does_not_read_cannot_be_given():
    # the oracle predicts nothing: it has no predictor to set
    with pytest.raises(
        ScenarioError,
        match=r"^period_predictor \(period_knowledge.predictor\): period_knowledge "
        r"is 'oracle' "
        r"\(!Oracle\), which has no field predictor",
    ):
        with_fields(Sim1Settings(), period_predictor="mean")
    with pytest.raises(ScenarioError, match="is 'predicted' .!Predicted., which has"):
        with_fields(
            Sim1Settings(), period_knowledge="predicted", online_phase=OnlinePhaseSpec()
        )
    # in a file: the variant's fields only (Drake's loader names the key)
    with pytest.raises(ScenarioError, match="predictor"):
        parse_scenario("sim1", "period_knowledge: !Oracle {predictor: mean}")
    # the layout of scilc 0.4 is refused as it was when it would be ignored
    with pytest.raises(
        ScenarioError, match="period_knowledge.predictor would be ignored"
    ):
        parse_scenario("sim1", "period_knowledge: {kind: oracle, predictor: mean}")
    with pytest.raises(ScenarioError, match="period_knowledge needs a tag"):
        parse_scenario("sim1", "period_knowledge: {estimator: {alpha: 0.3}}")


@dataclasses.dataclass
class Late(period_knowledge.PeriodKnowledge):
    """A kind added by a user: it always plays 10 % slower than predicted."""

    name: ClassVar[str] = "late"
    predictor: str = "last"

    def playback_periods(self, periods_s, desired_period_s):
        return 1.1 * period_knowledge.predicted_periods(
            self.predictor, periods_s, desired_period_s
        )


@pytest.fixture
def late_kind():
    period_knowledge.register_period_knowledge(Late)
    yield
    PERIOD_KNOWLEDGE.unregister("late")


def test_a_kind_added_to_the_registry_is_a_scenarios_choice(late_kind):
    # the registry line is all it takes: by name and by its tag
    scenario = with_fields(Sim1Settings(), period_knowledge="late", iterations=2)
    scenario.validate()
    np.testing.assert_allclose(
        scenario.knowledge().playback_periods([10.0, 9.0], 10.0), [11.0, 11.0]
    )
    tagged = parse_scenario("sim1", "period_knowledge: !Late {predictor: mean}")
    assert tagged.knowledge() == Late("mean")
    assert "!Late" in dump_scenario(tagged)
