"""The one law registry (core.ilc.laws.LAWS): every simulation and scilc learn
read it, so a law added there is a law of all of them."""

import dataclasses

import numpy as np
import pytest

from scilc_drake.app.learn import main as learn
from scilc_drake.core.ilc import (
    LAWS,
    ChannelModel,
    DTypeLaw,
    ImpedanceInverseLaw,
    LawConfig,
    LawEntry,
    LearningGrid,
    LearningModel,
    convergence_bound,
    laws_for,
    make_law,
)
from scilc_drake.core.ilc.laws import Law
from scilc_drake.experiments.scenarios import (
    SIM2_LAWS,
    ScenarioError,
    load_scenario,
)

RATES = (0.3, 0.2)
KH, KP, KV = np.diag([0.12, 0.14]), np.diag([10.0, 12.0]), np.diag([3.0, 4.0])
# the model-based laws' model: eq. (13) per axis (see test_model_laws)
MODEL = LearningModel(
    tuple(
        ChannelModel([[-(kp + kh) / kv]], [kh / kv], [1.0])
        for kh, kp, kv in zip(np.diag(KH), np.diag(KP), np.diag(KV), strict=True)
    )
)
FULL = LawConfig(RATES, None, KH, KP, KV, model=MODEL)
MODEL_LAWS = ("norm-optimal", "gradient", "inverse")


def test_every_registered_law_is_a_law_and_learns_zero_from_zero():
    grid = LearningGrid(1.0, 10)
    n = grid.num_points
    for name, entry in LAWS.items():
        law = entry.build(FULL)
        assert isinstance(law, Law), name
        assert law.memory == len(RATES) - 1
        term = law.learning_term(grid, np.zeros((n, 2)), np.ones(n, bool), 1.0)
        assert term.shape == (n, 2) and not term.any(), name


def test_which_law_learns_from_what():
    assert laws_for("error") == ("d-type", *MODEL_LAWS)
    assert set(laws_for("force")) == {"eq27", "impedance-inverse", *MODEL_LAWS}
    assert SIM2_LAWS == laws_for("force")  # the command line's choices
    with pytest.raises(ValueError, match="signal must be one of"):
        laws_for("torque")


def test_make_law_builds_what_the_classes_build():
    assert make_law("d-type", LawConfig(RATES, 2.0)) == DTypeLaw(
        RATES, derivative_filter_cutoff=2.0
    )
    built = make_law("impedance-inverse", FULL, "force")
    direct = ImpedanceInverseLaw(RATES, KH, KP, KV)
    # the same learning term on a ramp F' = s (dF'/ds = 1): Kh^-1 (Kv + (Kp + Kh) s)
    grid = LearningGrid(1.0, 10)
    ramp = np.repeat(grid.points[:, None], 2, axis=1)
    valid = np.ones(grid.num_points, bool)
    expected = np.linalg.solve(KH, (KV @ np.ones(2))[:, None] + (KP + KH) @ ramp.T).T
    for law in (built, direct):
        np.testing.assert_allclose(
            law.learning_term(grid, ramp, valid, 1.0), expected, rtol=1e-9
        )


@pytest.mark.parametrize(
    ("name", "config", "signal", "message"),
    [
        ("p-type", LawConfig(RATES), None, "law must be one of"),
        ("eq27", LawConfig(RATES), "error", "law must be one of d-type"),
        ("impedance-inverse", LawConfig(RATES, None, KH), "force",
         "needs impedance_stiffness, impedance_damping"),
    ],
)  # fmt: skip
def test_make_law_refuses_in_one_sentence(name, config, signal, message):
    with pytest.raises(ValueError, match=message):
        make_law(name, config, signal)


def test_simulation_one_learns_with_its_scenario_law():
    scenario = load_scenario("sim1")
    assert scenario.ilc.law == "d-type"
    assert scenario.make_ilc().law == DTypeLaw(tuple(scenario.ilc.learning_rates))
    # bound (24) with C B = 0.05 * 12, by hand: sum_j |1/5 - 0.6 beta_j|
    by_hand = sum(abs(0.2 - 0.6 * b) for b in scenario.ilc.learning_rates)
    assert scenario.bound() == pytest.approx(by_hand, rel=1e-12)
    scenario.ilc.law = "impedance-inverse"  # a force law: not Simulation I's
    with pytest.raises(
        ScenarioError, match="unknown ilc.law .impedance-inverse.; choose one of d-type"
    ):
        scenario.validate()


def test_simulation_two_bound_is_the_chosen_laws():
    scenario = load_scenario("sim2")
    gain = np.linalg.solve(scenario.Kh, scenario.Kv)  # Gamma of impedance-inverse
    CB = scenario.Kh @ np.linalg.inv(scenario.Kv)
    assert scenario.bound() == pytest.approx(
        convergence_bound(scenario.ilc.learning_rates, gain @ CB)
    )
    scenario.ilc.law = "eq27"
    assert scenario.bound() == pytest.approx(
        convergence_bound(scenario.ilc.learning_rates, CB)
    )


@dataclasses.dataclass(frozen=True)
class HalfLaw(DTypeLaw):
    """A law added by a user: half the D-type term."""

    @classmethod
    def from_config(cls, config):
        return cls(config.learning_rates)

    def learning_term(self, grid, aligned_signal, valid, grid_rate):
        return 0.5 * super().learning_term(grid, aligned_signal, valid, grid_rate)


def test_a_law_added_to_the_registry_is_everyones(monkeypatch, tmp_path):
    # One LAWS line makes a new law a choice of the scenarios and of scilc learn.
    monkeypatch.setitem(LAWS, "half", LawEntry(HalfLaw.from_config, ("error",)))
    scenario = load_scenario("sim1")
    scenario.ilc.law = "half"
    scenario.validate()
    assert isinstance(scenario.make_ilc().law, HalfLaw)
    from scilc_drake.app import learn as learn_module

    monkeypatch.setattr(learn_module, "LAWS", tuple(LAWS))
    folder = tmp_path / "learn"
    status = learn(["init", str(folder), "--desired-period-s", "1", "--learning-rates",
                    "0.5", "--law", "half"])  # fmt: skip
    assert status == 0
    assert isinstance(learn_module.make_ilc(learn_module.read_settings(folder)).law,
                      HalfLaw)  # fmt: skip


@pytest.mark.parametrize("name", [n for n in LAWS if n not in MODEL_LAWS])
def test_every_law_keeps_the_configs_derivative_filter(name):
    # (the model-based laws differentiate nothing: no derivative filter)
    law = make_law(name, dataclasses.replace(FULL, derivative_filter_cutoff=3.0))
    assert law.derivative_filter_cutoff == 3.0


def test_the_refusals_name_the_choices_exactly():
    with pytest.raises(ValueError, match=r"^signal must be one of error, force$"):
        laws_for("torque")
    with pytest.raises(
        ValueError,
        match=r"^law must be one of d-type, impedance-inverse, eq27, norm-optimal, "
        r"gradient, inverse, got 'p-type'$",
    ):
        make_law("p-type", LawConfig(RATES))
    with pytest.raises(
        ValueError,
        match=r"^law impedance-inverse needs human_stiffness, impedance_stiffness, "
        r"impedance_damping$",
    ):
        make_law("impedance-inverse", LawConfig(RATES))
