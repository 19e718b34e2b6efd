"""`scilc analyze`: what the lifted analysis (core.ilc.analysis) predicts for a
scenario's law, alignment and periods (Simulation I for now).

The model is Drake's: the plant linearised along the task (pydrake's
``FirstOrderTaylorApproximation`` at x_d(s) = y_d(s) / C, each grid point),
a linear time-varying model on the s-grid; for a trial at pace r (stretch,
phase) the s-domain model is (A / r, B / r) (dx/ds = (dx/dt) / r); for
zero-fill the grid is time and a trial of T_i fills its first T_i / step
samples. The law is eq. (23)'s D-type (first differences on the grid) with
eq. (22)'s memory: e_{i+1} = sum_j (I/(m+1) - beta_j H L S_i-j) e_{i-j}.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import ChannelModel
from scilc_drake.core.ilc.analysis import (
    frequency_curve,
    law_frequency_response,
    length_selector,
    lifted_law,
    ltv_lifted_matrix,
    memory_frequency_factor,
    memory_law_blocks,
    memory_law_radius,
    reach_probabilities,
    scalar_zoh_input_gain,
    zoh_impulse_response,
)

# the paces (or lengths) whose monotonic norm is computed: the extremes and
# the median of the scenario's periods (each norm is an SVD of N x N)
PACE_QUANTILES = (0.0, 0.5, 1.0)


def sim1_linearisation(settings) -> tuple[np.ndarray, np.ndarray, float]:
    """(A_k, B_k at the grid points s_0..s_{N-2}, C) of Simulation I's plant
    linearised along the task x_d(s) = y_d(s) / C (Drake; the scenario's
    :meth:`~scilc_drake.experiments.scenarios.Sim1Settings.linearisation`)."""
    return settings.linearisation()


def sim1_lifted_model(settings, rate: float = 1.0) -> np.ndarray:
    """H of Simulation I's linearised plant on the grid, at pace ``rate``."""
    a, b, c = sim1_linearisation(settings)
    return _lifted(a, b, c, settings.grid().step_s, rate)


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
    return c * scalar_zoh_input_gain(a / rate, b / rate, step)


def _window_norm(product: np.ndarray, rates) -> float:
    """sum_j ||I/(m+1) - beta_j P L||_2, the lifted window norm of eq. (22-23)
    for one trial's P L (at most 1: the window's largest error never grows)."""
    identity = np.eye(product.shape[0])
    return float(
        sum(
            _largest_singular_value(identity / len(rates) - beta * product)
            for beta in rates
        )
    )


def _d_type_curve(a: float, b: float, c: float, step: float, samples: int, rates):
    """The D-type law's frequency view on the scalar LTI model (a, b, c)."""
    response = zoh_impulse_response([[a]], [[b]], [[c]], step, samples)
    return frequency_curve(
        response,
        law_frequency_response("d-type", 1.0, response, step),
        step,
        learning_rates=rates,
    )


def _largest_singular_value(matrix: np.ndarray) -> float:
    """||matrix||_2: exact for a diagonal one (the impedance-inverse law's,
    0 when beta_j = 1/(m+1)), else ARPACK's largest singular value."""
    from scipy.sparse.linalg import ArpackError, svds

    diagonal = np.diagonal(matrix)
    if not np.any(matrix - np.diag(diagonal)):
        return float(np.max(np.abs(diagonal)))
    # ARPACK's start from a fixed vector: without v0 it draws one at random,
    # and the same settings gave norms that differed at its tolerance
    start = np.random.default_rng(0).standard_normal(min(matrix.shape))
    try:  # a few hundred products; clustered top values may not converge
        value = svds(
            matrix, k=1, tol=1e-8, maxiter=20, v0=start, return_singular_vectors=False
        )
        return float(value[0])
    except ArpackError:  # (ArpackNoConvergence too) the dense SVD
        return float(np.linalg.norm(matrix, ord=2))


# norms within this relative distance of the largest are one (ARPACK's
# tolerance is 1e-8): the worst length named is the shortest of them
NORM_TIE = 1e-6


def _worst(norms: dict[float, float]) -> tuple[float, float]:
    """(the largest window norm, the shortest length within NORM_TIE of it):
    trials at or above Td fill the grid alike, and rounding must not pick one."""
    largest = max(norms.values())
    return largest, min(p for p, n in norms.items() if n >= largest * (1 - NORM_TIE))


# the analysis holds a few N x N matrices of the grid (8 N^2 bytes each):
# 4001 points are ~130 MB apiece; a finer grid is refused, not allocated
MAX_ANALYSIS_GRID_POINTS = 4001


def _check_covered(settings) -> None:
    """InputError (one line) for what the analysis does not model yet, and
    for a grid too fine for its N x N matrices (before any is allocated)."""
    points = round(settings.periods.desired_period_s / settings.ilc.grid_step_s) + 1
    if points > MAX_ANALYSIS_GRID_POINTS:
        raise InputError(
            f"scilc analyze builds N x N matrices of the grid: at most "
            f"{MAX_ANALYSIS_GRID_POINTS} grid points, the scenario has {points} "
            "(raise ilc.grid_step_s)"
        )
    if settings.ilc.pace_basis != "none":
        raise InputError(
            "scilc analyze does not cover a pace basis yet (ilc.pace_basis)"
        )
    if settings.periods.variation.name != "speed":
        raise InputError(
            f"scilc analyze covers periods.variation 'speed', not "
            f"{settings.periods.variation.name!r} (yet)"
        )
    if settings.knowledge().name != "oracle":
        raise InputError(
            "scilc analyze assumes period_knowledge 'oracle' (T_i known), "
            f"not {settings.knowledge().name!r}"
        )
    if settings.ilc.q_filter_cutoff_hz or settings.ilc.derivative_filter_cutoff_hz:
        raise InputError("scilc analyze does not cover the ilc filters yet")


# scilc analyze's expectation over a model-based law's paces: the periods'
# quantiles (each an N x N product); its companion matrix at most this size
MODEL_LAW_QUANTILES = (0.1, 0.3, 0.5, 0.7, 0.9)
MAX_COMPANION_SIZE = 1500
# a model-based law's analysis forms N x N products at each of ~7 paces (and
# an eigenvalue problem of N): at most this many grid points (~10 s)
MAX_MODEL_LAW_POINTS = 1201


def _model_law_response(law, channel, sigma: float, step: float, samples: int):
    """L(e^jw) of a model-based law on the LTI ``channel`` (the law's own
    model, scaled as the law has it) at pace 1: norm-optimal conj(M) / (|M|^2
    + w sigma^2), gradient (step / sigma^2) conj(M), inverse Q / M with Q the
    zero-phase Butterworth's |H|^2."""
    from scilc_drake.core.ilc.analysis import plant_response

    response = zoh_impulse_response(channel.A, channel.B, channel.C, step, samples)

    def evaluate(w):
        model = plant_response(response, w)
        if law.name == "norm-optimal":
            return np.conj(model) / (
                np.abs(model) ** 2 + law.input_change_weight * sigma**2
            )
        if law.name == "gradient":
            return law.step / sigma**2 * np.conj(model)
        from scipy import signal as scipy_signal

        b, a = scipy_signal.butter(2, law.filter_cutoff_hz, fs=1.0 / step)
        _, h = scipy_signal.freqz(b, a, worN=w)
        return np.abs(h) ** 2 / model

    return evaluate


CURVE_POINTS = 2048  # frequencies of the frequency view (core default)
# the laws analyze_sim2 models itself (a model-based law: analyze_model_law)
SIM2_LAWS = ("impedance-inverse", "eq27")


def _peak(curve: dict) -> tuple[float, float]:
    """(sup |Q (1 - L P)|, its frequency in Hz) of a frequency curve."""
    where = int(np.argmax(curve["magnitude"]))
    return float(curve["magnitude"][where]), float(curve["frequency_hz"][where])


def _at_task_frequency(curve: dict, grid) -> float:
    """|Q (1 - L P)| at the task's own frequency 1 / Td: what each trial
    leaves of an error shaped like the task (the circle, y_d's slowest sine)."""
    return float(
        np.interp(
            1.0 / grid.desired_period_s, curve["frequency_hz"], curve["magnitude"]
        )
    )


def _with_curve(figures: dict, curve: dict | None, wanted: bool) -> dict:
    """The figures, with the curve (lists, for --figure) only when wanted."""
    if wanted and curve is not None:
        figures["frequency_curve"] = {
            key: np.asarray(value).tolist() for key, value in curve.items()
        }
    return figures


def analyze_model_law(settings, curve: bool = False) -> dict:
    """The figures of a model-based law (core.ilc.model_laws) on the
    scenario's own model, taken as the truth (so ``model_law.model_gain_factor``
    is a model error the figures see): per channel, trial i's error operator
    on the learning signal is I/(m+1) - beta_j P_r L_r (P_r the model re-timed
    to the trial's pace, L_r the law's lifted matrix at that pace and length;
    zero-fill: pace 1, the trial's prefix). Expected: the mean of P_r L_r over
    the periods' quantiles MODEL_LAW_QUANTILES; monotonic: the window norm at
    the periods' min, median and max; the frequency view: the LTI model (Sim
    I: the linearisation's mean) at pace 1. The slowest channel is reported."""
    ilc = settings.make_ilc()
    law, grid = ilc.law, ilc.grid
    rates = np.asarray(law.learning_rates)
    step, size = grid.step_s, grid.num_points
    if size > MAX_MODEL_LAW_POINTS:
        raise InputError(
            f"scilc analyze: a model-based law's analysis forms N x N products per "
            f"pace: at most {MAX_MODEL_LAW_POINTS} grid points, the scenario has "
            f"{size} (raise ilc.grid_step_s)"
        )
    if rates.size * size > MAX_COMPANION_SIZE and rates.size > 1:
        raise InputError(
            f"scilc analyze: a model-based law with memory m = {rates.size - 1} "
            f"on {size} grid points needs a {rates.size * size}-square companion "
            f"matrix (at most {MAX_COMPANION_SIZE}): use memory_m 0 or a coarser grid"
        )
    truth = settings.learning_model()
    periods = np.asarray(settings.trial_periods(), dtype=float)
    zero_fill = settings.ilc.method == "zero-fill"

    def pace(period):
        if zero_fill:
            return 1.0, min(int(round(period / step)) + 1, size)
        return grid.desired_period_s / period, size

    picks = np.unique(np.quantile(periods, PACE_QUANTILES, method="nearest"))
    expected_periods = np.unique(
        np.quantile(periods, MODEL_LAW_QUANTILES, method="nearest")
    )
    identity = np.eye(size - 1)
    channels = []
    periods_used = [float(p) for p in np.union1d(picks, expected_periods)]
    laws = {p: law.lifted_matrices(grid, *pace(p)) for p in periods_used}
    done = {}  # channels whose model and law's model are another's: its figures

    def key(model: ChannelModel) -> bytes:
        return model.A.tobytes() + model.B.tobytes() + model.C.tobytes()

    for k, channel in enumerate(truth.channels):
        same = key(channel) + key(law.model.channels[k])
        if same in done:
            channels.append(dict(done[same]))
            continue
        products = {}
        for period in periods_used:
            rate, count = pace(float(period))
            plant = channel.discretise(step, rate, size - 1).dense()
            # the error at grid points 1 .. N-1: the first is the initial
            # condition's, which no input moves (as the D-type analysis's H)
            product = plant @ laws[period][k]
            products[float(period)] = product[1:, 1:]
        expected = np.mean([products[float(p)] for p in expected_periods], axis=0)
        radius = memory_law_radius(
            [identity / rates.size - beta * expected for beta in rates]
        )
        norms = {float(p): _window_norm(products[p], rates) for p in picks}
        frozen = channel
        if channel.time_varying:
            frozen = ChannelModel(
                channel.A.mean(axis=0), channel.B.mean(axis=0), channel.C
            )
        lawful = law.model.channels[k]
        if lawful.time_varying:
            lawful = ChannelModel(
                lawful.A.mean(axis=0), lawful.B.mean(axis=0), lawful.C
            )
        response = zoh_impulse_response(frozen.A, frozen.B, frozen.C, step, size - 1)
        view = frequency_curve(  # (not `curve`: the caller's wish for it)
            response,
            _model_law_response(
                law, lawful, law.nominal_norms(grid)[k], step, size - 1
            ),
            step,
            learning_rates=rates,
        )
        peak, peak_hz = _peak(view)
        worst_norm, worst_period = _worst(norms)
        channels.append({
            "expected_spectral_radius": radius,
            "worst_monotonic_norm": worst_norm,
            "worst_length_s": worst_period,
            "frequency_peak": peak,
            "frequency_peak_hz": peak_hz,
            "task_frequency_factor": _at_task_frequency(view, grid),
            "frequency_curve": view,
        })  # fmt: skip
        done[same] = channels[-1]
    slowest = int(np.argmax([c["expected_spectral_radius"] for c in channels]))
    slowest_curve = channels[slowest].pop("frequency_curve")
    for other in channels:
        other.pop("frequency_curve", None)
    figures = {
        "simulation": settings.SIMULATION,
        "method": settings.ilc.method,
        "law": settings.ilc.law_name,
        "bound_24": None,  # bound (24) is the D-type law's
        **channels[slowest],
        "model_gain_factor": settings.ilc.law.model_gain_factor,
    }
    if settings.SIMULATION == "sim2":
        figures["axis"] = settings.task.space[slowest]
        figures["model"] = (
            "the impedance model of eq. (13) per task axis (the scenario's gains)"
        )
    else:
        figures["model"] = (
            "Drake's FirstOrderTaylorApproximation along y_d, per grid point"
        )
    return _with_curve(figures, slowest_curve, curve)


def _finite_figures(analyze):
    """``analyze`` with NumPy's overflow raised inside it and every figure
    checked finite: an analysis that overflows (learning rates of 1e200) is
    an InputError naming what overflowed, never numbers made of infinities."""

    @functools.wraps(analyze)
    def checked(settings, curve: bool = False) -> dict:
        try:
            with np.errstate(over="raise"):
                figures = analyze(settings, curve=curve)
        except FloatingPointError:
            overflowed = ["the lifted operators"]
        else:
            overflowed = [
                name
                for name, value in figures.items()
                if isinstance(value, float) and not math.isfinite(value)
            ]
            view = figures.get("frequency_curve")
            if view is not None and not all(
                np.all(np.isfinite(values)) for values in view.values()
            ):
                overflowed.append("the frequency view")
        if overflowed:
            raise InputError(
                f"the analysis overflowed ({', '.join(overflowed)} not finite): "
                f"ilc.learning_rates {settings.ilc.learning_rates} are too large "
                "for this plant"
            )
        return figures

    return checked


@_finite_figures
def analyze_sim1(settings, curve: bool = False) -> dict:
    """The figures `scilc analyze sim1` prints (see the module); ``curve``
    adds the frequency view's curve (``frequency_curve``, for --figure)."""
    settings.validate()
    if settings.ilc.model_based:
        _check_covered(settings)
        return analyze_model_law(settings, curve)
    ilc = settings.make_ilc()
    if settings.ilc.law_name != "d-type":
        raise InputError(
            f"scilc analyze covers the d-type law, not {settings.ilc.law_name!r}"
        )
    _check_covered(settings)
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
            return _window_norm(product * length_selector(samples, length), rates)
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
            return _window_norm(model @ law, rates)

    norms = {float(p): window_norm(float(p)) for p in np.unique(picks)}
    worst_norm, worst_period = _worst(norms)
    # the frequency view: the LTI model at the task's mean linearisation
    curve_values = _d_type_curve(a.mean(), b.mean(), c, step, samples, rates)
    peak, peak_hz = _peak(curve_values)
    figures = {
        "simulation": "sim1",
        "method": settings.ilc.method,
        "law": settings.ilc.law_name,
        "bound_24": float(settings.bound()),  # as the run's summary gives it
        "expected_spectral_radius": radius,
        "worst_monotonic_norm": worst_norm,
        "worst_length_s": worst_period,
        "frequency_peak": peak,
        "frequency_peak_hz": peak_hz,
        "task_frequency_factor": _at_task_frequency(curve_values, grid),
        "model": "Drake's FirstOrderTaylorApproximation along y_d, per grid point",
    }
    return _with_curve(figures, curve_values, curve)


@_finite_figures
def analyze_sim2(settings, curve: bool = False) -> dict:
    """The figures `scilc analyze sim2` prints: per task axis, the impedance
    model of eq. (13), Kv dF'/dt + (Kp + Kh) F' = Kh e' (e' = X_h - X_r, the
    reference's error; the arm assumed to realise the impedance model), the
    learner's input e' and its learning signal F'. The error recursion on e'
    is e'_{i+1} = sum_j (I/(m+1) - beta_j L G) e'_{i-j}, G the lifted eq. (13)
    at the trial's pace:

    - ``impedance-inverse``: L inverts eq. (13) with the model's own gains,
      L G = I (the pace included: it differentiates at the trial's rate), so
      the recursion is per sample z^(m+1) = sum_j (1/(m+1) - beta_j) z^(m-j);
    - ``eq27``: the D-type law on F', L = d/ds: L G has C B = Kh / Kv.

    The axis with the largest expected radius (the slowest) is reported
    (``axis``), its window norm at the periods' min, median and max."""
    settings.validate()
    _check_covered(settings)
    if settings.ilc.model_based:
        return analyze_model_law(settings, curve)
    if settings.ilc.law_name not in SIM2_LAWS:  # a law registered by a user
        raise InputError(
            f"scilc analyze sim2 covers the {' and '.join(SIM2_LAWS)} laws, not "
            f"{settings.ilc.law_name!r}"
        )
    if settings.ilc.method == "zero-fill":
        raise InputError(
            "scilc analyze sim2 covers stretch and phase, not zero-fill (yet)"
        )
    ilc = settings.make_ilc()
    grid, rates = ilc.grid, np.asarray(ilc.law.learning_rates)
    step, samples = grid.step_s, grid.num_intervals
    periods = np.asarray(settings.trial_periods(), dtype=float)
    picks = np.unique(np.quantile(periods, PACE_QUANTILES, method="nearest"))
    identity = np.eye(samples)
    inverse = settings.ilc.law_name == "impedance-inverse"  # L G = I (the model's)

    def axis_model(channel):  # the scenario's eq. (13) model of the axis
        return np.full(samples, channel.A[0, 0]), np.full(samples, channel.B[0, 0])

    def expected_radius(channel):
        if inverse:
            expected = identity
        else:  # eq27 (causal): E[L G]'s diagonal C B_d(r) / step
            a, b = axis_model(channel)
            diagonals = [
                _markov_diagonal(a, b, 1.0, step, grid.desired_period_s / p)
                for p in periods
            ]
            expected = np.diag(np.mean(diagonals, axis=0) / step)
        return memory_law_radius(
            [identity / rates.size - beta * expected for beta in rates]
        )

    axes = settings.learning_model().channels
    radii = [expected_radius(channel) for channel in axes]
    axis = int(np.argmax(radii))  # the axis that converges slowest
    a, b = axis_model(axes[axis])
    if inverse:
        products = {float(p): identity for p in picks}
        curve_values = {  # L P = 1 at every frequency: the memory's roots
            "frequency_hz": np.linspace(0.0, 0.5 / step, CURVE_POINTS),
            "magnitude": memory_frequency_factor(np.ones(CURVE_POINTS), rates),
        }
    else:  # eq27: the D-type law on F' (first differences on the grid)
        products = {}
        for period in picks:
            model = _lifted(a, b, 1.0, step, grid.desired_period_s / period)
            products[float(period)] = lifted_law("d-type", 1.0, model, step) @ model
        curve_values = _d_type_curve(a[0], b[0], 1.0, step, samples, rates)
    peak, peak_hz = _peak(curve_values)
    norms = {
        period: _window_norm(product, rates) for period, product in products.items()
    }
    worst_norm, worst_period = _worst(norms)
    worst = {
        "expected_spectral_radius": radii[axis],
        "worst_monotonic_norm": worst_norm,
        "worst_length_s": worst_period,
        "frequency_peak": peak,
        "frequency_peak_hz": peak_hz,
        "task_frequency_factor": _at_task_frequency(curve_values, grid),
        "axis": settings.task.space[axis],
    }
    figures = {
        "simulation": "sim2",
        "method": settings.ilc.method,
        "law": settings.ilc.law_name,
        "bound_24": float(settings.bound()),  # as the run's summary gives it
        **worst,
        "model": "the impedance model of eq. (13) per task axis (the scenario's gains)",
    }
    return _with_curve(figures, curve_values, curve)
