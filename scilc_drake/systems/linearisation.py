"""A Drake system linearised along a trajectory of states: the learning
model of the model-based laws (core.ilc.model_laws) for a plant Drake can
differentiate (a SymbolicVectorSystem, a MultibodyPlant, any system with
AutoDiff support)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Context, System
from pydrake.systems.primitives import FirstOrderTaylorApproximation


def _input_context(system: System, input_port, input_value) -> Context:
    """A context with ``input_port`` fixed at ``input_value`` and the
    system's other inputs at zero."""
    context = system.CreateDefaultContext()
    for k in range(system.num_input_ports()):
        port = system.get_input_port(k)
        value = input_value if k == input_port.get_index() else 0.0
        port.FixValue(context, np.broadcast_to(value, (port.size(),)).copy())
    return context


def linearise_along(
    system: System,
    states: np.ndarray,
    input_value,
    input_port=None,
    output_port=None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A_k, B_k, C_k, D_k) of ``system`` at each row of ``states`` (K, n),
    from ``input_port`` (fixed at ``input_value``; the other inputs at zero)
    to ``output_port`` (both default to the first), by pydrake's
    ``FirstOrderTaylorApproximation`` at each point: arrays (K, n, n),
    (K, n, m), (K, p, n), (K, p, m). RuntimeError when Drake cannot
    differentiate the system (e.g. a Python LeafSystem without AutoDiff)."""
    input_port = system.get_input_port(0) if input_port is None else input_port
    output_port = system.get_output_port(0) if output_port is None else output_port
    context = _input_context(system, input_port, input_value)
    matrices = []
    for state in np.atleast_2d(np.asarray(states, dtype=float).T).T:
        context.SetContinuousState(np.atleast_1d(state))
        affine = FirstOrderTaylorApproximation(
            system, context, input_port.get_index(), output_port.get_index()
        )
        matrices.append((affine.A(), affine.B(), affine.C(), affine.D()))
    return tuple(np.array(column) for column in zip(*matrices, strict=True))


def linearised_model(
    system: System, input_port, output_port, state, input_value
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of ``system`` linearised at one ``state`` (None: the
    default context's), :func:`linearise_along` at one point."""
    if state is None:
        state = (
            system.CreateDefaultContext().get_continuous_state_vector().CopyToVector()
        )
    A, B, C, D = linearise_along(
        system, np.atleast_1d(np.asarray(state, float))[None], input_value,
        input_port, output_port,
    )  # fmt: skip
    return A[0], B[0], C[0], D[0]
