"""The robust controller of section 6: sliding mode with a boundary layer."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

MODES = ("sat", "sign", "off")


def boundary_layer(u_tilde_ub, eta, omega_max):
    """phi = (ut_ub + eta) / omega_max, eq. (104)."""
    return (np.asarray(u_tilde_ub, float) + np.asarray(eta, float)) / np.asarray(omega_max, float)


class BoundaryLayerSlidingController(LeafSystem):
    """u of eqs (87)-(104), per task axis (x and y decoupled, eq. 82).

    With the TIRT error e = x_t - x (eq 85):

        s   = ed + B e + C int_0^t e dtau                      (87)
        u   = (Kp - C) e + (Kv - B) ed - rho                    (93)
        rho = (ut_ub + eta) sgn(s)                 mode "sign"  (94)
        rho = (ut_ub + eta) sat(s / phi)           mode "sat"   (97)
        phi = (ut_ub + eta) / omega_max                         (104)

    and u = 0 in mode "off". (eq 94 as printed gives +(ut_ub + eta) for
    s < 0; the sign function, -(ut_ub + eta), is meant.) With u in the
    object law (eq 3) the sliding variable obeys sd = u~ - rho (eq 95):
    inside the layer a first-order low-pass filter of the perturbation with
    break frequency omega_max (eqs 99-101).

    Inputs ``tirt`` = [x_t, xd_t], ``x_measured`` = [x, xd]; outputs ``u``
    and ``s`` (2 each). The integral of e is a discrete state advanced every
    control period (forward Euler); u and s are computed from the sampled
    inputs and that state, so they are held between control instants.
    """

    def __init__(self, *, kp, kv, B, C, eta, u_tilde_ub, omega_max, mode: str, period: float):
        super().__init__()
        if mode not in MODES:
            raise ValueError(f"mode = {mode!r}: must be one of {MODES}")
        self.mode = mode
        self._kp, self._kv = np.asarray(kp, float), np.asarray(kv, float)
        self._B, self._C = np.asarray(B, float), np.asarray(C, float)
        self.gain = np.asarray(u_tilde_ub, float) + np.asarray(eta, float)
        self.phi = boundary_layer(u_tilde_ub, eta, omega_max)
        self._T = float(period)
        self._tirt = self.DeclareVectorInputPort("tirt", 4)
        self._x = self.DeclareVectorInputPort("x_measured", 4)
        self._integral = self.DeclareDiscreteState(2)
        deps = {self._tirt.ticket(), self._x.ticket(), self.discrete_state_ticket(self._integral)}
        self.DeclareVectorOutputPort("u", 2, self._calc_u, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("s", 2, self._calc_s, prerequisites_of_calc=deps)
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._T, 0.0, self._integrate)

    def _errors(self, context):
        tirt, x = self._tirt.Eval(context), self._x.Eval(context)
        return tirt[0:2] - x[0:2], tirt[2:4] - x[2:4]

    def sliding_variable(self, context):
        e, ed = self._errors(context)
        integral = context.get_discrete_state(self._integral).value()
        return ed + self._B * e + self._C * integral, e, ed

    def rho(self, s):
        if self.mode == "sign":
            return self.gain * np.sign(s)
        return self.gain * np.clip(s / self.phi, -1.0, 1.0)

    def _calc_u(self, context, output: BasicVector):
        if self.mode == "off":
            output.SetFromVector(np.zeros(2))
            return
        s, e, ed = self.sliding_variable(context)
        output.SetFromVector((self._kp - self._C) * e + (self._kv - self._B) * ed - self.rho(s))

    def _calc_s(self, context, output: BasicVector):
        output.SetFromVector(self.sliding_variable(context)[0])

    def _integrate(self, context, state):
        e, _ = self._errors(context)
        integral = context.get_discrete_state(self._integral).value()
        state.get_mutable_discrete_state(self._integral).SetFromVector(integral + self._T * e)
