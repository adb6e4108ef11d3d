"""The paper's closed-form load distribution without friction (eqs 64-81),
with the corrections of docs/theory.md §10; used to check the QP."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class ClosedForm:
    """chi = [l0x, l0y, l1x, l1y], the forces f = [f_d0, f_d1] it gives
    (eqs 17-18), the case (2 or 3) and the multipliers of eqs 72-74 / 79-81
    in the paper's chi-space convention (v1, v2 of h1, h2; v3 or v4)."""

    case: int
    chi: np.ndarray
    f: np.ndarray
    multipliers: dict


def paper_closed_form(f_d, masses, g, internal_force) -> ClosedForm:
    """Cases 2 and 3 of section 5 (friction rows h5-h8 neglected,
    tau'_i = g_i as in eq 46):

    Case 2 (f_dx > 0; v3 = 0, h4 = 0): l0x = 1 - z0x/f_dx, l1x = -z1x/f_dx.
    Case 3 (f_dx < 0; v4 = 0, h3 = 0): l0x = -z0x/f_dx, l1x = 1 - z1x/f_dx.
    Both: l0y = 1/2 - z0y/f_dy + (m11 + m12 - m01 - m02) g / (2 f_dy),
          l1y = 1/2 - z1y/f_dy - (m11 + m12 - m01 - m02) g / (2 f_dy).
    (The paper prints z0x / z1x in the l_y formulas; z0y / z1y are meant.)
    Phi_d0 = -Phi_d1 = internal_force = [z0x, z0y].

    Multipliers (the paper's chi-space Lagrangian, eq 60): v1 = -f_dx^2,
    v4 = f_dx (Case 2) or v3 = -f_dx (Case 3), and

        v2 = -f_dy^2 / 2 - (m01 + m02 + m11 + m12) g f_dy / 2.

    Eqs (73) and (80) print (m11 + m12 - m01 - m02) in v2; stationarity
    in l0y, f_dy (f_d0y + (m01 + m02) g) + v2 = 0 with f_d0y from eq (70),
    gives the sum (checked against Drake's duals in the tests). In Drake's
    force-space duals: y_eq = (-v1 / f_dx, -v2 / f_dy), y_h3 = v3, y_h4 = v4.

    Cases 1 and 4 have no KKT point (tests/test_load_distribution.py); a
    degenerate f_dx = 0 or f_dy = 0 raises ValueError: chi is not defined
    there.
    """
    f_dx, f_dy = (float(v) for v in f_d)
    m01, m02, m11, m12 = (float(m) for m in masses)
    z0x, z0y = (float(v) for v in internal_force)
    z1x, z1y = -z0x, -z0y
    if f_dx == 0.0 or f_dy == 0.0:
        raise ValueError(f"f_d = {f_d}: the closed form needs f_dx f_dy != 0")
    dm = (m11 + m12 - m01 - m02) * g
    l0y = 0.5 - z0y / f_dy + dm / (2 * f_dy)
    l1y = 0.5 - z1y / f_dy - dm / (2 * f_dy)
    v2 = -0.5 * f_dy ** 2 - 0.5 * (m01 + m02 + m11 + m12) * g * f_dy
    if f_dx > 0:
        case, l0x, l1x = 2, 1 - z0x / f_dx, -z1x / f_dx
        mult = {"v1": -f_dx ** 2, "v2": v2, "v4": f_dx}
    else:
        case, l0x, l1x = 3, -z0x / f_dx, 1 - z1x / f_dx
        mult = {"v1": -f_dx ** 2, "v2": v2, "v3": -f_dx}
    chi = np.array([l0x, l0y, l1x, l1y])
    F = np.array([f_dx, f_dy])
    f = np.concatenate([F * chi[:2] + [z0x, z0y], F * chi[2:] + [z1x, z1y]])
    return ClosedForm(case=case, chi=chi, f=f, multipliers=mult)
