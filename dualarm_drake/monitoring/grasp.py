"""What the plant says about the grasp: measured contact forces and slip."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import BasicVector, LeafSystem


class ContactForceMonitor(LeafSystem):
    """The force each fingertip applies to the box, from the plant's
    contact results (point-pair and hydroelastic contacts alike).

    Input ``contact_results``; output ``f_contact`` = [f_arm0x, f_arm0y,
    f_arm1x, f_arm1y] in world coordinates (eq. 1's f_arm0, f_arm1), zero
    for a fingertip that has lost contact.
    """

    def __init__(self, plant, *, box_body, tip_bodies, box_geometry, tip_geometries):
        super().__init__()
        self._box_body = box_body
        self._tip_bodies = list(tip_bodies)
        self._box_geom = box_geometry
        self._tip_geoms = list(tip_geometries)
        self._results = self.DeclareAbstractInputPort(
            "contact_results", plant.get_contact_results_output_port().Allocate())
        self.DeclareVectorOutputPort(
            "f_contact", 4, self._calc, prerequisites_of_calc={self._results.ticket()})

    def _calc(self, context, output: BasicVector):
        results: ContactResults = self._results.Eval(context)
        f = np.zeros(4)
        for k in range(results.num_point_pair_contacts()):
            info = results.point_pair_contact_info(k)
            a, b = info.bodyA_index(), info.bodyB_index()
            force_on_b = info.contact_force()[:2]
            for i, tip in enumerate(self._tip_bodies):
                if a == tip and b == self._box_body:
                    f[2 * i:2 * i + 2] += force_on_b
                elif b == tip and a == self._box_body:
                    f[2 * i:2 * i + 2] -= force_on_b
        for k in range(results.num_hydroelastic_contacts()):
            info = results.hydroelastic_contact_info(k)
            surface = info.contact_surface()
            # F_Ac_W acts on the body of geometry M.
            force_on_m = info.F_Ac_W().translational()[:2]
            for i, tip in enumerate(self._tip_geoms):
                if surface.id_M() == self._box_geom and surface.id_N() == tip:
                    f[2 * i:2 * i + 2] += force_on_m
                elif surface.id_N() == self._box_geom and surface.id_M() == tip:
                    f[2 * i:2 * i + 2] -= force_on_m
        output.SetFromVector(f)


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

    def slip_from_state(self, x):
        """[slip0, slip1] from the plant's full state vector x."""
        return self.slip([x[i] for i in self.tip_y_indices], x[self.box_y_index])
