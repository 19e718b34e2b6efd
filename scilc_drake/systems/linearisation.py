"""A Drake system linearised along a trajectory of states: the learning
model of the model-based laws (core.ilc.model_laws) for a plant Drake can
differentiate (a SymbolicVectorSystem, a MultibodyPlant, any system with
AutoDiff support)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import System
from pydrake.systems.primitives import FirstOrderTaylorApproximation


def linearise_along(
    system: System, states: np.ndarray, input_value: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(A_k, B_k, C_k) of ``system`` at each row of ``states`` (K, n) with its
    input fixed at ``input_value`` (pydrake's ``FirstOrderTaylorApproximation``
    at each point): arrays (K, n, n), (K, n, m), (K, p, n)."""
    context = system.CreateDefaultContext()
    system.get_input_port(0).FixValue(context, np.atleast_1d(input_value))
    a, b, c = [], [], []
    for state in np.atleast_2d(np.asarray(states, dtype=float).T).T:
        context.SetContinuousState(np.atleast_1d(state))
        affine = FirstOrderTaylorApproximation(system, context)
        a.append(affine.A())
        b.append(affine.B())
        c.append(affine.C())
    return np.array(a), np.array(b), np.array(c)


def linearised_model(
    system: System, input_port, output_port, state, input_value
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, C, D) of ``system`` linearised at ``state`` with ``input_port``
    fixed at ``input_value`` (the other inputs at zero), from
    ``input_port`` to ``output_port`` (pydrake's FirstOrderTaylorApproximation;
    RuntimeError when Drake cannot differentiate the system, e.g. a Python
    LeafSystem without AutoDiff support)."""
    context = system.CreateDefaultContext()
    for k in range(system.num_input_ports()):
        port = system.get_input_port(k)
        if port.get_index() == input_port.get_index():
            port.FixValue(context, np.broadcast_to(input_value, (port.size(),)).copy())
        else:
            port.FixValue(context, np.zeros(port.size()))
    if state is not None:
        context.SetContinuousState(np.atleast_1d(np.asarray(state, dtype=float)))
    affine = FirstOrderTaylorApproximation(
        system, context, input_port.get_index(), output_port.get_index()
    )
    return affine.A(), affine.B(), affine.C(), affine.D()
