"""`scilc analyze`: what the lifted analysis (core.ilc.analysis) predicts for a
scenario's law, alignment and periods (issue 22; Simulation I for now).

The model is Drake's: the plant linearised along the task (pydrake's
``FirstOrderTaylorApproximation`` at x_d(s) = y_d(s) / C, each grid point),
a linear time-varying model on the s-grid; for a trial at pace r (stretch,
phase) the s-domain model is (A / r, B / r) (dx/ds = (dx/dt) / r); for
zero-fill the grid is time and a trial of T_i fills its first T_i / step
samples. The law is eq. (23)'s D-type (first differences on the grid) with
eq. (22)'s memory: e_{i+1} = sum_j (I/(m+1) - beta_j H L S_i-j) e_{i-j}.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.primitives import FirstOrderTaylorApproximation

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc.analysis import (
    frequency_peak,
    law_frequency_response,
    length_selector,
    lifted_law,
    ltv_lifted_matrix,
    memory_law_blocks,
    memory_law_radius,
    reach_probabilities,
    zoh_impulse_response,
)

# the paces (or lengths) whose monotonic norm is computed: the extremes and
# the median of the scenario's periods (each norm is an SVD of N x N)
PACE_QUANTILES = (0.0, 0.5, 1.0)


def sim1_linearisation(settings) -> tuple[np.ndarray, np.ndarray, float]:
    """(A_k, B_k at the grid points s_0..s_{N-1}, C) of Simulation I's plant
    linearised along the task x_d(s) = y_d(s) / C (Drake)."""
    from scilc_drake.experiments.sim1 import sim1_desired, sim1_symbolic_plant

    plant = sim1_symbolic_plant(settings)
    grid = settings.make_ilc().grid
    output_gain = settings.plant.output_gain
    states = np.asarray(sim1_desired(settings)(grid.points), dtype=float) / output_gain
    context = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(context, [0.0])  # affine in u: any u
    a, b = [], []
    for state in states[:-1]:
        context.SetContinuousState([state])
        affine = FirstOrderTaylorApproximation(plant, context)
        a.append(affine.A()[0, 0])
        b.append(affine.B()[0, 0])
        c = affine.C()[0, 0]
    return np.array(a), np.array(b), float(c)


def sim1_lifted_model(settings, rate: float = 1.0) -> np.ndarray:
    """H of Simulation I's linearised plant on the grid, at pace ``rate``."""
    a, b, c = sim1_linearisation(settings)
    return _lifted(a, b, c, settings.make_ilc().grid.step_s, rate)


def _lifted(a, b, c, step: float, rate: float) -> np.ndarray:
    steps = a.size
    return ltv_lifted_matrix(
        (a / rate)[:, None, None],
        (b / rate)[:, None, None],
        np.full((steps + 1, 1, 1), c),
        step,
    )


def _markov_diagonal(a, b, c, step: float, rate: float) -> np.ndarray:
    """H_r's diagonal C B_d,k (what ltv_lifted_matrix puts there)."""
    return c * _scalar_b_d(a / rate, b / rate, step)


def _scalar_b_d(a, b, step: float) -> np.ndarray:
    """B_d of a scalar step held over ``step``: (e^(a step) - 1) / a b."""
    a_dt = a * step
    factor = np.where(
        np.abs(a_dt) > 1e-8,
        np.expm1(a_dt) / np.where(a_dt == 0.0, 1.0, a_dt),
        1.0 + 0.5 * a_dt,
    )
    return factor * b * step


def _largest_singular_value(matrix: np.ndarray) -> float:
    from scipy.sparse.linalg import svds

    return float(svds(matrix, k=1, return_singular_vectors=False)[0])


def analyze_sim1(settings) -> dict:
    """The figures `scilc analyze sim1` prints (see the module)."""
    settings.validate()
    ilc = settings.make_ilc()
    if settings.ilc.law != "d-type":
        raise InputError(
            f"scilc analyze covers the d-type law, not {settings.ilc.law!r}"
        )
    if settings.ilc.pace_basis != "none":
        raise InputError(
            "scilc analyze does not cover a pace basis yet (ilc.pace_basis)"
        )
    if settings.periods.variation != "speed":
        raise InputError(
            f"scilc analyze covers periods.variation 'speed', not "
            f"{settings.periods.variation!r} (yet)"
        )
    if settings.period_knowledge.kind != "oracle":
        raise InputError(
            "scilc analyze assumes period_knowledge.kind 'oracle' (T_i known), "
            f"not {settings.period_knowledge.kind!r}"
        )
    if settings.ilc.q_filter_cutoff_hz or settings.ilc.derivative_filter_cutoff_hz:
        raise InputError("scilc analyze does not cover the ilc filters yet")
    grid, rates = ilc.grid, np.asarray(ilc.law.learning_rates)
    step = grid.step_s
    periods = np.asarray(settings.trial_periods(), dtype=float)
    a, b, c = sim1_linearisation(settings)
    nominal = _lifted(a, b, c, step, 1.0)
    law = lifted_law("d-type", 1.0, nominal, step)
    samples = nominal.shape[0]
    picks = np.quantile(periods, PACE_QUANTILES, method="nearest")
    if settings.ilc.method == "zero-fill":  # the grid is time, trials cut
        lengths = np.minimum(np.round(periods / step).astype(int), samples)
        reach = reach_probabilities(samples, lengths)
        radius = memory_law_radius(memory_law_blocks(nominal, law, rates, reach))
        product = nominal @ law

        def window_norm(period):
            length = min(int(round(period / step)), samples)
            selected = product * length_selector(samples, length)
            return sum(
                _largest_singular_value(np.eye(samples) / rates.size - beta * selected)
                for beta in rates
            )
    else:  # stretch, phase: the model re-timed to each trial's pace
        # the D-type law is causal: the recursion's spectrum is set by the
        # diagonal of E[H_r] L alone (core.ilc.analysis._causal), H_r's
        # diagonal C B_d(r): the expected model needs no N x N per pace
        diagonal = np.mean(
            [
                _markov_diagonal(a, b, c, step, grid.desired_period_s / p)
                for p in periods
            ],
            axis=0,
        )
        radius = memory_law_radius(memory_law_blocks(np.diag(diagonal), law, rates))

        def window_norm(period):
            model = _lifted(a, b, c, step, grid.desired_period_s / period)
            product = model @ law
            return sum(
                _largest_singular_value(np.eye(samples) / rates.size - beta * product)
                for beta in rates
            )

    norms = {float(p): window_norm(float(p)) for p in np.unique(picks)}
    worst_period = max(norms, key=norms.get)
    # the frequency view: the LTI model at the task's mean linearisation
    response = zoh_impulse_response([[a.mean()]], [[b.mean()]], [[c]], step, samples)
    peak, peak_hz = frequency_peak(
        response, law_frequency_response("d-type", 1.0, response, step), step
    )
    return {
        "simulation": "sim1",
        "method": settings.ilc.method,
        "law": settings.ilc.law,
        "bound_24": float(ilc.law.bound(settings.system_CB())),
        "expected_spectral_radius": radius,
        "worst_monotonic_norm": norms[worst_period],
        "worst_length_s": worst_period,
        "frequency_peak": peak,
        "frequency_peak_hz": peak_hz,
        "model": "Drake's FirstOrderTaylorApproximation along y_d, per grid point",
    }
