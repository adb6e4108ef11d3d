"""The load distribution vector chi of eqs (15)-(18).

The paper writes each arm's share as

    f_d0 = F chi_0 + Phi_d0,   f_d1 = F chi_1 + Phi_d1,   F = diag(f_d),

with chi_0 = [l0x, l0y], chi_1 = [l1x, l1y] and the internal force
Phi_d0 = -Phi_d1 (eq 8), so that chi_0 + chi_1 = [1, 1] (h1, h2). The
distributor solves for the forces (energy_qp.EnergyQP); chi is read back
from them, and is defined on an axis only where F is invertible there.
"""

from __future__ import annotations

import math

import numpy as np

from dualarm_drake.controller.generic import maximum

#: F = diag(f_d) is singular on axis j when |f_dj| <= CHI_EPS (1 + |f_d|_max).
CHI_EPS = 1e-9


def chi_defined(dx, dy, eps=CHI_EPS):
    """(x, y): is F = diag(f_d) invertible on that axis, |f_dj| > eps (1 +
    max(|f_dx|, |f_dy|)). Floats give bools; arrays of samples give bool
    arrays; symbolic expressions give Formulas."""
    ax, ay = abs(dx), abs(dy)
    larger = np.maximum(ax, ay) if isinstance(ax, np.ndarray) else maximum(ax, ay)
    limit = eps * (1.0 + larger)
    return ax > limit, ay > limit


def chi_from_forces(f, f_d, internal_force, eps=CHI_EPS):
    """chi = [l0x, l0y, l1x, l1y] of eqs (15)-(18) from the forces f =
    [f_d0, f_d1], f_di = F chi_i + Phi_di with Phi_d0 = -Phi_d1 =
    internal_force:

        l0j = (f_d0j - Phi_j) / f_dj,   l1j = (f_d1j + Phi_j) / f_dj.

    Where F is singular on axis j (chi_defined) chi_j is not defined: NaN,
    and the matching entry of the returned mask is False.

    f (4) and f_d (2) for one step, or N x 4 and N x 2 for N logged
    samples; returns (chi (... x 4), defined (... x 2)) as numpy arrays.
    """
    f = np.asarray(f, float)
    f_d = np.asarray(f_d, float)
    dx, dy = f_d[..., 0], f_d[..., 1]
    px, py = (float(v) for v in internal_force)
    defined_x, defined_y = chi_defined(dx, dy, eps)
    with np.errstate(divide="ignore", invalid="ignore"):
        chi = np.stack([np.where(defined_x, (f[..., 0] - px) / dx, math.nan),
                        np.where(defined_y, (f[..., 1] - py) / dy, math.nan),
                        np.where(defined_x, (f[..., 2] + px) / dx, math.nan),
                        np.where(defined_y, (f[..., 3] + py) / dy, math.nan)], axis=-1)
    return chi, np.stack([np.asarray(defined_x), np.asarray(defined_y)], axis=-1)
