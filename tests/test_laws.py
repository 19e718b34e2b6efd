"""The one law registry (core.ilc.laws.LAWS): every simulation and scilc learn
read it, so a law added there is a law of all of them."""

import dataclasses
from typing import ClassVar

import numpy as np
import pytest

from scilc_drake.app.learn import main as learn
from scilc_drake.core.ilc import (
    LAWS,
    ChannelModel,
    DTypeLaw,
    ImpedanceInverseLaw,
    LawContext,
    LawEntry,
    LearningGrid,
    LearningModel,
    convergence_bound,
    laws_for,
    make_law,
    register_law,
    unregister_law,
)
from scilc_drake.core.ilc.laws import Law
from scilc_drake.experiments.scenario_files import load_scenario, parse_scenario
from scilc_drake.experiments.scenarios import SIM2_LAWS, ScenarioError, dump_scenario
from tests.helpers import GRID, exactly

RATES = (0.3, 0.2)
KH, KP, KV = np.diag([0.12, 0.14]), np.diag([10.0, 12.0]), np.diag([3.0, 4.0])
# the model-based laws' model: eq. (13) per axis (see test_model_laws)
MODEL = LearningModel(
    tuple(
        ChannelModel([[-(kp + kh) / kv]], [kh / kv], [1.0])
        for kh, kp, kv in zip(np.diag(KH), np.diag(KP), np.diag(KV), strict=True)
    )
)
FULL = LawContext(RATES, None, KH, KP, KV, model=MODEL)
MODEL_LAWS = ("norm-optimal", "gradient", "inverse")


def test_every_registered_law_is_a_law_and_learns_zero_from_zero():
    grid = LearningGrid(1.0, 10)
    n = grid.num_points
    for name, entry in LAWS.items():
        law = entry.variant().build(FULL)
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
    assert make_law("d-type", LawContext(RATES, 2.0)) == DTypeLaw(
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
        ("p-type", LawContext(RATES), None, "law must be one of"),
        ("eq27", LawContext(RATES), "error", "law must be one of d-type"),
        ("impedance-inverse", LawContext(RATES, None, KH), "force",
         "needs impedance_stiffness, impedance_damping"),
    ],
)  # fmt: skip
def test_make_law_refuses_in_one_sentence(name, config, signal, message):
    with pytest.raises(ValueError, match=message):
        make_law(name, config, signal)


def test_simulation_one_learns_with_its_scenario_law():
    scenario = load_scenario("sim1")
    assert scenario.ilc.law_name == "d-type"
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
class ScaledLaw(DTypeLaw):
    """A law added by a user: the D-type term times a factor."""

    factor: float = 0.5

    def learning_term(self, grid, aligned_signal, valid, grid_rate):
        term = super().learning_term(grid, aligned_signal, valid, grid_rate)
        return self.factor * term


@dataclasses.dataclass
class Scaled:
    """Its variant: what a scenario's ilc.law holds (``!Scaled {factor: 0.25}``
    or ``scaled``)."""

    name: ClassVar[str] = "scaled"
    # the factor on the D-type term
    factor: float = 0.5

    def validate(self, block, grid_step_s):
        if not 0 < self.factor <= 1:
            raise ScenarioError(f"{block}.factor must be in (0, 1], got {self.factor}")

    def build(self, context):
        return ScaledLaw(context.learning_rates, factor=self.factor)


@pytest.fixture
def scaled_law():
    register_law(LawEntry(Scaled, ("error",)))
    yield
    unregister_law("scaled")


def test_a_law_and_its_parameter_added_in_one_place_are_everyones(
    scaled_law, monkeypatch, tmp_path, capsys
):
    # One class and one register_law line make a new law, with its own
    # parameter, a choice of the scenarios (by name and by tag, its field
    # checked and dumped) and of scilc learn (an init option of its own).
    scenario = load_scenario("sim1")
    scenario.ilc.law = "scaled"
    scenario.validate()
    assert scenario.make_ilc().law == ScaledLaw(
        (0.2, 0.18, 0.16, 0.14, 0.12), factor=0.5
    )
    tagged = parse_scenario("sim1", "ilc: {law: !Scaled {factor: 0.25}}")
    assert tagged.make_ilc().law.factor == 0.25
    assert "law: !Scaled\n" in dump_scenario(tagged)
    assert parse_scenario("sim1", dump_scenario(tagged)) == tagged
    with pytest.raises(ScenarioError, match=r"^ilc.law.factor must be in \(0, 1\]"):
        parse_scenario("sim1", "ilc: {law: !Scaled {factor: 2.0}}").validate()
    # another variant's field cannot be written
    with pytest.raises(ScenarioError, match="factor"):
        parse_scenario("sim1", "ilc: {law: !DType {factor: 0.25}}")
    from scilc_drake.app import learn as learn_module
    from scilc_drake.app.learn_files import read_settings

    monkeypatch.setattr(learn_module, "LAWS", tuple(LAWS))
    folder = tmp_path / "learn"
    status = learn(["init", str(folder), "--desired-period-s", "1", "--learning-rates",
                    "0.5", "--law", "scaled", "--factor", "0.75"])  # fmt: skip
    assert status == 0
    law = read_settings(folder).make_ilc().law
    assert isinstance(law, ScaledLaw) and law.factor == 0.75
    capsys.readouterr()
    status = learn(["init", str(tmp_path / "other"), "--desired-period-s", "1",
                    "--learning-rates", "0.5", "--factor", "0.75"])  # fmt: skip
    assert status == 2
    assert "--factor is not for --law d-type" in capsys.readouterr().err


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
        make_law("p-type", LawContext(RATES))
    with pytest.raises(
        ValueError,
        match=r"^law impedance-inverse needs human_stiffness, impedance_stiffness, "
        r"impedance_damping$",
    ):
        make_law("impedance-inverse", LawContext(RATES))


def test_a_law_needs_a_learning_rate():
    with pytest.raises(
        ValueError, match=exactly("beta needs at least one learning rate (m + 1 >= 1)")
    ):
        DTypeLaw(())


def test_the_d_type_gain_multiplies_the_derivative_and_the_bound():
    gain = np.array([[2.0, 0.0], [1.0, 0.5]])
    law = DTypeLaw((0.4,), gain=gain)
    s = GRID.points
    z = np.column_stack([s, 3 * s])  # dz/ds = (1, 3)
    term = law.learning_term(GRID, z, np.ones(GRID.num_points, bool), 1.0)
    np.testing.assert_allclose(term[100], [2.0, 2.5], atol=1e-9)
    CB = np.diag([1.0, 2.0])
    expected = np.linalg.norm(np.eye(2) - 0.4 * gain @ CB, ord=2)
    assert law.bound(CB) == pytest.approx(expected, rel=1e-12)
    assert DTypeLaw((0.4,)).bound(CB) == pytest.approx(
        np.linalg.norm(np.eye(2) - 0.4 * CB, ord=2), rel=1e-12
    )


def test_the_impedance_inverse_term_by_hand_and_zero_where_no_data():
    """Scalar: L = (Kv r dF/ds + (Kp + Kh) F) / Kh on the valid prefix, 0 after;
    F = 2 s (dF/ds = 2), r = 1.25: L = (7 x 2.5 + 20.12 x 2 s) / 0.12."""
    Kh, Kp, Kv = 0.12, 20.0, 7.0
    law = ImpedanceInverseLaw([0.5, 0.3], [[Kh]], [[Kp]], [[Kv]])
    assert law.learning_rates == (0.5, 0.3)
    s = GRID.points
    valid = s <= 6.0
    term = law.learning_term(GRID, 2 * s, valid, 1.25)
    assert term.shape == (GRID.num_points,)
    expected = (Kv * 1.25 * 2.0 + (Kp + Kh) * 2 * s) / Kh
    np.testing.assert_allclose(term[valid], expected[valid], rtol=1e-9)
    np.testing.assert_array_equal(term[~valid], 0.0)


def test_the_impedance_inverse_law_filters_its_derivative():
    """With a cutoff the derivative goes through the Q-filter. F = 0.01 sin(2 pi
    40 s), Kh = Kv = 1, Kp = 0: L = dF/dt + F. Unfiltered, central differences
    give dF/dt the amplitude 0.01 sin(2 pi 40 h) / h = 0.59; filtered at 5 Hz it
    keeps 1 / (1 + 8^4) of it, and L is F to 1e-3."""
    s = GRID.points
    force = 0.01 * np.sin(2 * np.pi * 40.0 * s)
    raw = ImpedanceInverseLaw([1.0], [[1.0]], [[0.0]], [[1.0]])
    filtered = ImpedanceInverseLaw(
        [1.0], [[1.0]], [[0.0]], [[1.0]], derivative_filter_cutoff=5.0
    )
    valid = np.ones(GRID.num_points, bool)
    inner = slice(100, -100)
    noisy = raw.learning_term(GRID, force, valid, 1.0)[inner]
    clean = filtered.learning_term(GRID, force, valid, 1.0)[inner]
    assert np.abs(noisy).max() > 0.5
    np.testing.assert_allclose(clean, force[inner], atol=1e-3)
