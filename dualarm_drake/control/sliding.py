"""The robust controller of section 6: sliding mode with a boundary layer."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

MODES = ("sat", "sign", "off")


def sliding_variable(e, ed, integral, B, C):
    """s = ed + B e + C int_0^t e dtau, eq. (87): floats per axis, or arrays
    of logged samples (N x 2) against per-axis gains."""
    return ed + B * e + C * integral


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

    Inputs ``tirt`` = [x_t, xd_t], ``x_measured`` = [x, xd]; outputs ``u``,
    ``s`` and ``integral`` (2 each). The integral of e is a discrete state
    advanced every control period (forward Euler) and output as is; u and s
    are computed from the sampled inputs and that state, so they are held
    between control instants. (The logs record ``integral``, a state
    output port with no Python callback, and compute s from it with
    sliding_variable, the same formula as the port.)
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
        # Plain floats for the per-step arithmetic.
        self._BC = (self._B.tolist(), self._C.tolist())
        self._u_gains = ((self._kp - self._C).tolist(), (self._kv - self._B).tolist())
        self._gain, self._phi = self.gain.tolist(), self.phi.tolist()
        self._tirt = self.DeclareVectorInputPort("tirt", 4)
        self._x = self.DeclareVectorInputPort("x_measured", 4)
        self._integral = self.DeclareDiscreteState(2)
        deps = {self._tirt.ticket(), self._x.ticket(), self.discrete_state_ticket(self._integral)}
        self.DeclareVectorOutputPort("u", 2, self._calc_u, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("s", 2, self._calc_s, prerequisites_of_calc=deps)
        self.DeclareStateOutputPort("integral", self._integral)
        self.DeclarePeriodicDiscreteUpdateEvent(self._T, 0.0, self._integrate)

    def _errors(self, context):
        """e = x_t - x and ed = xd_t - xd (eq 85), as float pairs."""
        t0, t1, t2, t3 = self._tirt.Eval(context).tolist()
        x0, x1, x2, x3 = self._x.Eval(context).tolist()
        return (t0 - x0, t1 - x1), (t2 - x2, t3 - x3)

    def sliding_variable(self, context):
        """(s, e, ed) of eq. (87)."""
        e, ed = self._errors(context)
        i0, i1 = context.get_discrete_state().value(self._integral).tolist()
        (B0, B1), (C0, C1) = self._BC
        return (sliding_variable(e[0], ed[0], i0, B0, C0),
                sliding_variable(e[1], ed[1], i1, B1, C1)), e, ed

    def sliding_variable_from_logs(self, tirt, x_measured, integral):
        """s (N x 2) from logged tirt, x_measured and integral samples."""
        tirt, x = np.asarray(tirt), np.asarray(x_measured)
        return sliding_variable(tirt[:, :2] - x[:, :2], tirt[:, 2:] - x[:, 2:],
                                np.asarray(integral), self._B, self._C)

    def rho(self, s):
        """(ut_ub + eta) sgn(s) or sat(s / phi), eqs (94), (97)."""
        out = []
        for sj, kj, pj in zip(s, self._gain, self._phi):
            if self.mode == "sign":
                out.append(kj * ((sj > 0) - (sj < 0)))
            else:
                out.append(kj * min(1.0, max(-1.0, sj / pj)))
        return out

    def _calc_u(self, context, output: BasicVector):
        if self.mode == "off":
            output.SetFromVector([0.0, 0.0])
            return
        s, e, ed = self.sliding_variable(context)
        rho = self.rho(s)
        (a0, a1), (b0, b1) = self._u_gains
        output.SetFromVector([a0 * e[0] + b0 * ed[0] - rho[0], a1 * e[1] + b1 * ed[1] - rho[1]])

    def _calc_s(self, context, output: BasicVector):
        output.SetFromVector(self.sliding_variable(context)[0])

    def _integrate(self, context, state):
        (e0, e1), _ = self._errors(context)
        i0, i1 = context.get_discrete_state().value(self._integral).tolist()
        state.get_mutable_value(self._integral)[:] = (
            [i0 + self._T * e0, i1 + self._T * e1])
