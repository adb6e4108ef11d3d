# revolute_ramp with its arms from a model file of one's own: two copies of
# models/planar_two_link.urdf (the same links, masses and inertias as
# revolute_ramp's generated arms), welded to the world with Drake's
# ModelDirectives as hardware_sim's scenarios spell them. The fingertip is
# the URDF's frame "tip"; the controller adds the sphere, and reads J_i(q),
# H_i(q), C_i qd and g_i off the same file. Its run equals revolute_ramp's
# to rounding (tests/test_user_arm.py). To use an arm of your own, point
# add_model's file at your SDF or URDF (file:arm.urdf, read from this
# file's folder, or file:///path/arm.urdf), weld its base where it stands,
# and name its fingertip frame: scenario/examples/own_arm.yaml is a whole
# example, its URDF beside it.
name: revolute_urdf
duration: 5.0
seed: 0
object:
  mass: 1.0
  size: [0.2, 0.2]
  initial_position: [0.0, 0.0]
arm0:
  kind: revolute
  directives:
  - add_model:
      name: left_arm
      file: package://dualarm_drake/models/planar_two_link.urdf
  - add_weld:
      parent: world
      child: left_arm::base
      X_PC:
        translation: [-0.3, 0.15, 0.0]
  fingertip_frame: tip
  elbow: up
  fingertip_radius: 0.02
arm1:
  kind: revolute
  directives:
  - add_model:
      name: right_arm
      file: package://dualarm_drake/models/planar_two_link.urdf
  - add_weld:
      parent: world
      child: right_arm::base
      X_PC:
        translation: [0.6, 0.15, 0.0]
        rotation: !Rpy { deg: [0.0, 0.0, 180.0] }
  fingertip_frame: tip
  elbow: up
  fingertip_radius: 0.02
contact:
  mu: 0.5
  model: point
  stiffness: 1.0e5
plant:
  time_step: 0.001
reference:
  waypoints: [[0.0, 0.0], [0.3, 0.3]]
  segment_durations: [3.0]
controller:
  mode: sat
  kp: [25.0, 25.0]
  kv: [10.0, 10.0]
  B: [20.0, 20.0]
  C: [100.0, 100.0]
  eta: [0.5, 0.5]
  u_tilde_ub: [1.0, 1.0]
  omega_max: [100.0, 100.0]
distributor:
  solver: active_set
  friction_safety_factor: 1.5
  min_normal_force: 1.0
  internal_force: [5.0, 0.0]
