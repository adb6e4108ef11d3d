"""Contexts of a LoadDistribution with one step's inputs fixed, shared by
the distributor's tests (pytest puts this folder on the import path)."""

import numpy as np

from dualarm_drake.controller.distribution.warm_start import active_set_code

#: The ``grasp`` of a level box held at +-0.1 m.
LEVEL = [-0.1, 0.0, 0.1, 0.0, 0.0]


def held(forces, active_set):
    """The previous_step hold's output: forces, active set, its code."""
    return np.r_[forces, active_set, active_set_code(list(active_set))]


def fixed_context(system, f_d, tau_prime, m_d=0.0, grasp=LEVEL):
    """A context of ``system`` (a LoadDistribution) with its inputs fixed."""
    context = system.CreateDefaultContext()
    for name, value in (("f_d", f_d), ("m_d", [m_d]), ("grasp", grasp),
                        ("tau_prime0", tau_prime[:2]), ("tau_prime1", tau_prime[2:])):
        system.GetInputPort(name).FixValue(context, value)
    return context


def held_context(system, f_d, tau_prime, forces, side, theta=0.0):
    """fixed_context on a level grasp turned by theta, with the previous
    step (forces, active set) held."""
    context = fixed_context(system, f_d, tau_prime, grasp=LEVEL[:4] + [theta])
    hold = system.GetSubsystemByName("previous_step")
    hold.GetMyMutableContextFromRoot(context).SetDiscreteState(held(forces, side))
    return context
