"""The layout of the load distributor's ``certificate`` vector, and the
paper's active-set case.

One certificate per control step, 22 entries, parts in this order
(CERTIFICATE):

    kkt (5):         [residual, stationarity, primal, dual, complementarity]
                     of the step's QP (kkt.kkt_certificate), each relative
                     to the problem's scale; NaN on a relaxed (infeasible)
                     step, whose forces are not a KKT point of the grasp's
                     QP and are not certified;
    status (7):      [feasible, certified, refined, case_id, chi_defined_x,
                     chi_defined_y, python] (1.0 / 0.0 flags, case_id 0..63;
                     python = 1.0 where the Python LoadDistributor solved
                     the step, 0.0 where the C++ warm start certified it,
                     warm_start.py);
    active_set (10): one entry per row h3..h8 (eqs 52-57) then the effort
                     rows tau01..tau12: +1 lower bound active, -1 upper
                     bound active, 0 inactive or absent.
"""

from __future__ import annotations

import itertools
import typing

import numpy as np

#: Names of the grasp rows, in the paper's numbering (eqs 52-57).
GRASP_ROWS = ("h3", "h4", "h5", "h6", "h7", "h8")
#: Names of the optional joint-force rows.
EFFORT_ROWS = ("tau01", "tau02", "tau11", "tau12")
#: The rows of the ``active_set`` part, in order.
ACTIVE_SET_ROWS = GRASP_ROWS + EFFORT_ROWS
#: Entries of the ``kkt`` and ``status`` parts.
KKT = ("residual", "stationarity", "primal", "dual", "complementarity")
STATUS = ("feasible", "certified", "refined", "case_id", "chi_defined_x", "chi_defined_y",
          "python")
#: Layout of the ``certificate`` vector: (part, size) in order.
CERTIFICATE = (("kkt", len(KKT)), ("status", len(STATUS)), ("active_set", len(ACTIVE_SET_ROWS)))
CERTIFICATE_SIZE = sum(size for _, size in CERTIFICATE)
#: bit j of the case id stands for row h_(j+3).
_CASE_BITS = tuple(1 << j for j in range(len(GRASP_ROWS)))
_CASE_BITS_ARRAY = np.array(_CASE_BITS)


def certificate_slices(offset: int = 0) -> typing.Dict[str, slice]:
    """Each part of the ``certificate`` vector, as slices (shifted by offset)."""
    out, start = {}, offset
    for name, size in CERTIFICATE:
        out[name] = slice(start, start + size)
        start += size
    return out


def split_certificate(values) -> typing.Dict[str, np.ndarray]:
    """{"kkt", "status", "active_set"} of a ``certificate`` value (or of
    logged samples, parts along the last axis)."""
    values = np.asarray(values)
    return {name: values[..., rows] for name, rows in certificate_slices().items()}


def active_set_index(row_names) -> typing.List[int]:
    """Where each of a QP's rows (by name) sits in the ``active_set`` part."""
    return [ACTIVE_SET_ROWS.index(name) for name in row_names]


def active_set_vector(index, side) -> typing.List[float]:
    """The ``active_set`` part (10 floats) of a QP's sides (+1, -1, 0 per
    row), its rows placed by ``index`` (active_set_index)."""
    active = [0.0] * len(ACTIVE_SET_ROWS)
    for i, s in zip(index, side):
        if s:
            active[i] = float(s)
    return active


def case_id(active_set):
    """The paper's case of an active set: bit j set where h_(j+3) is active
    (0..63). ``active_set`` is the ``active_set`` part (entries +1, -1, 0):
    a sequence of floats (one step, returns an int) or an array of logged
    samples (... x 10, returns an int array)."""
    if isinstance(active_set, np.ndarray):
        return (active_set[..., :len(GRASP_ROWS)] != 0) @ _CASE_BITS_ARRAY
    return sum(itertools.compress(_CASE_BITS, active_set))
