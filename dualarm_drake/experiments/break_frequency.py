"""The boundary layer's break frequency as the closed loop realises it,
under the paper's arm law and under the augmented object.

Inside the boundary layer (mode sat, Kp = C, Kv = B: u = -rho, rho = omega_max
s) the sliding variable obeys sd = u~ - rho (eq 95), and the perturbation u~
itself holds a part of rho (docs/theory.md §12):

- the paper's arm law: (m0 + M) u~ contains -(d + M) u, so sd + kappa
  omega_max s = (the rest), kappa = m^0 / (m0 + M): the arms' PD loops resist
  with their whole mass the acceleration u asks of the box;
- the augmented object: (m0 + M) u~ contains d a', a' holding rho, so kappa
  = 1 - d / (m0 + M): only the box's own mass error is left.

d = m0 - m^0, M the true arms' task-space mass along the axis. The measure:
the box held at rest at its start, a step force at ``start`` on the box; s
relaxes to its new rest value as exp(-kappa omega_max t), and the rate is
fitted to log |s - s_end| where it is above 5 % of its peak.
"""

from __future__ import annotations

import numpy as np

from dualarm_drake.controller.uncertainty import arm_task_masses
from dualarm_drake.scenario.config import replace
from dualarm_drake.simulation.simulate import simulate


def predicted_kappa(scenario) -> np.ndarray:
    """kappa [x, y] of the scenario's arm law (module docstring), from its
    true box and arm masses (the model's over model_mass_scale)."""
    m0, m_model = scenario.object.mass, scenario.model_object_mass()
    scales = (scenario.arm0.model_mass_scale, scenario.arm1.model_mass_scale)
    M = sum(np.diag(m) / c for m, c in zip(arm_task_masses(scenario), scales))
    if scenario.controller.augmented_object:
        return 1.0 - (m0 - m_model) / (m0 + M)
    return m_model / (m0 + M)


def measured_rate(t, s, start, settle=0.005) -> np.ndarray:
    """The decay rate [1/s] of each column of s towards its last value
    after ``start`` (+ settle), fitted to log |s - s_end| where it is
    above 5 % of its peak."""
    window = t > start + settle
    rates = []
    for j in range(s.shape[1]):
        y = s[window, j] - s[-1, j]
        keep = np.abs(y) > 0.05 * np.max(np.abs(y))
        rates.append(-np.polyfit(t[window][keep], np.log(np.abs(y[keep])), 1)[0])
    return np.array(rates)


def break_frequencies(scenario, *, force=(0.3, 0.3), start=0.5, duration=1.5) -> dict:
    """For the paper's arm law and the augmented object: the predicted
    break frequency kappa omega_max and the measured rate of s, per axis
    [x, y], on ``scenario`` held at rest at its start with a step force
    on the box (module docstring). Returns {law: {"predicted", "measured",
    "kappa"}}."""
    x0 = list(scenario.reference.waypoints[0])
    held = replace(scenario, **{
        "reference.waypoints": [x0, x0], "reference.segment_durations": [1.0],
        "reference.orientations": None, "duration": duration, "disturbance.kind": "step",
        "disturbance.force": list(force), "disturbance.start_time": start,
        "disturbance.duration": 0.0})
    out = {}
    for law, augmented in (("paper", False), ("augmented", True)):
        s = replace(held, **{"controller.augmented_object": augmented})
        logs = simulate(scenario=s, out_dir=None, figures=False).logs
        kappa = predicted_kappa(s)
        out[law] = {"kappa": kappa.tolist(),
                    "predicted": (kappa * np.asarray(s.controller.omega_max, float)).tolist(),
                    "measured": measured_rate(logs["t"], logs["s"][:, :2], start).tolist()}
    return out
