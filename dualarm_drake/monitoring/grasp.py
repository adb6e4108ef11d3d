"""What the plant says about the grasp: measured contact forces and slip."""

from __future__ import annotations

import dataclasses
import typing

import numpy as np

from dualarm_drake.control.affine import AffineBlock


def fingertip_contact_forces(J) -> AffineBlock:
    """The force each fingertip applies to the box, from the plant's
    generalized contact forces on each arm, in Drake's C++ primitives.

    The model's only collision geometries are the box and the two
    fingertips, so arm i's generalized contact force is J_i^T f_(box on
    tip i) (while the fingertips do not touch each other, i.e. while there
    is a box between them), and the force the fingertip applies to the box
    (eq. 1's f_arm,i, world coordinates) is f_arm,i = -J_i^-T tau_c,i.
    Point-pair and hydroelastic contacts alike; zero for a fingertip that
    has lost contact. (tests/test_plant.py checks it against the plant's
    ContactResults, pair by pair.)

    Inputs ``arm0_contact_forces``, ``arm1_contact_forces`` (2 each: the
    plant's generalized_contact_forces output ports of the arms); output
    ``f_contact`` = [f_arm0x, f_arm0y, f_arm1x, f_arm1y].
    """
    D = np.zeros((4, 4))
    for i, Ji in enumerate(J):
        D[2 * i:2 * i + 2, 2 * i:2 * i + 2] = -np.linalg.inv(np.asarray(Ji, float)).T
    return AffineBlock("fingertip_contact_forces",
                       [("arm0_contact_forces", 2), ("arm1_contact_forces", 2)],
                       "f_contact", D, np.zeros(4))


def slip(y_tips, y_box, initial_offsets):
    """Tangential displacement of each fingertip on its box face,

        slip_i = (y_tip,i - y_box) - (y_tip,i - y_box)|_(t=0),

    from the plant's own state (not the controller's estimate): floats, or
    arrays of logged samples. Returns [slip0, slip1]."""
    return [y - y_box - o for y, o in zip(y_tips, initial_offsets)]


@dataclasses.dataclass(frozen=True)
class SlipGauge:
    """Where slip() reads the plant's state, and the offsets at t = 0.

    Args:
        box_y_index: the box's y in the plant's state vector.
        tip_y_indices: each fingertip's y (joint 1 of each arm, y_tip,i =
            q_i1) in the plant's state vector.
        initial_offsets: (y_tip,i - y_box) at t = 0.
    """

    box_y_index: int
    tip_y_indices: typing.Tuple[int, int]
    initial_offsets: typing.Tuple[float, float]

    def from_state(self, x):
        """[slip0, slip1] of the plant's full state vector x."""
        return slip([x[i] for i in self.tip_y_indices], x[self.box_y_index], self.initial_offsets)

    def from_instance_states(self, box_state, arm0_state, arm1_state):
        """[slip0, slip1] of the box's and the arms' own states ([q; v]
        along axis 0: vectors, or rows x samples as logged)."""
        return slip([arm0_state[0], arm1_state[0]], box_state[1], self.initial_offsets)
