"""The allowed values of the scenario's choice fields. The schema owns them
(validation.validate_scenario checks against them); the modules that act on
a choice import them from here, so that the scenario layer imports nothing
above it.
"""

# controller.mode: the sliding term, sat (eq 97), sign (eq 94) or off (controller/laws/sliding.py).
MODES = ("sat", "sign", "off")
# distributor.solver: the energy QP's solver (controller/distribution/energy_qp.py).
SOLVERS = ("clarabel", "osqp", "active_set")
# sensors.object_position: where the controller reads the box's x, y (controller/laws/estimator.py).
SOURCES = ("leader", "pose_sensor")
# disturbance.kind: the external force's time profile (station/disturbance.py).
KINDS = ("none", "constant", "step", "sinusoid", "impulse")
