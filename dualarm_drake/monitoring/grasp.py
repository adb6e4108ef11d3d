"""What the plant says about the grasp: measured contact forces and slip."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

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


class SlipMonitor(LeafSystem):
    """Tangential displacement of each fingertip on the box face,

        slip_i = (y_tip,i - y_box) - (y_tip,i - y_box)|_(t=0),

    from the plant's own state (not the controller's estimate). Input
    ``plant_state``; output ``slip`` = [slip0, slip1].
    """

    def __init__(self, plant, *, box_y_index, tip_y_indices, initial_offsets=(0.0, 0.0)):
        super().__init__()
        self.box_y_index = int(box_y_index)
        self.tip_y_indices = [int(i) for i in tip_y_indices]
        self.initial_offsets = [float(v) for v in initial_offsets]
        self._state = self.DeclareVectorInputPort(
            "plant_state", plant.num_positions() + plant.num_velocities())
        self.DeclareVectorOutputPort(
            "slip", 2, self._calc, prerequisites_of_calc={self._state.ticket()})

    def _calc(self, context, output: BasicVector):
        output.SetFromVector(self.slip_from_state(self._state.Eval(context)))

    def slip(self, y_tips, y_box):
        """[slip0, slip1] from the fingertips' and the box's y (floats or
        arrays of samples)."""
        return [y - y_box - o for y, o in zip(y_tips, self.initial_offsets)]

    def slip_from_instance_states(self, box_state, arm0_state, arm1_state):
        """[slip0, slip1] from the box's and the arms' own states ([q; v]
        along axis 0: vectors, or rows x samples as logged): y_tip,i =
        q_i1, y_box = the box's q_y."""
        return self.slip([arm0_state[0], arm1_state[0]], box_state[1])

    def slip_from_state(self, x):
        """[slip0, slip1] from the plant's full state vector x."""
        return self.slip([x[i] for i in self.tip_y_indices], x[self.box_y_index])
