# The paper's method on two planar arms of three revolute joints each
# (links 0.4, 0.35 and 0.15 m): they carry the box, free to turn, up a 0.3
# m diagonal ramp in 3 s while it turns from 0 to pi/6, then hold it. The
# distributor balances the moment too (G f = [f_d; m_d] with the measured
# contact points), on the faces turned by the measured theta, with J_c,i(q,
# theta) the contact points' Jacobians. Each arm is redundant: its law
# uses the dynamically consistent inverse of J and holds, in J's null
# space, its last link along the face's normal into the box
# (arm*.posture_kp, posture_kv), so its fingertip hardly rolls.
#
# Geometry: the last link points into the face, so each arm's first two
# links reach the wrist 0.15 m behind its fingertip. The bases sit 0.25 m
# above the start, 0.33 m outside the start's fingertips: along the path
# each wrist stays 0.28-0.54 m from its base, inside the first two links'
# reach [0.05, 0.75] m with the elbows bent, the joints inside +-3.1 rad.
name: revolute_turn
duration: 5.0
seed: 0
object:
  mass: 1.0
  size: [0.2, 0.2]
  initial_position: [0.0, 0.0]
  rotation: free
arm0:
  kind: revolute
  link_lengths: [0.4, 0.35, 0.15]
  link_masses: [1.2, 0.8, 0.3]
  base_position: [-0.45, 0.25]
  base_angle: 0.0
  elbow: up
  fingertip_radius: 0.02
  joint_lower: -3.1
  joint_upper: 3.1
arm1:
  kind: revolute
  link_lengths: [0.4, 0.35, 0.15]
  link_masses: [1.2, 0.8, 0.3]
  base_position: [0.75, 0.25]
  base_angle: 3.141592653589793
  elbow: up
  fingertip_radius: 0.02
  joint_lower: -3.1
  joint_upper: 3.1
contact:
  mu: 0.5
  model: point
  stiffness: 1.0e5
plant:
  time_step: 0.001
reference:
  waypoints: [[0.0, 0.0], [0.3, 0.3]]
  segment_durations: [3.0]
  orientations: [0.0, 0.5235987755982988]
controller:
  mode: sat
  kp: [25.0, 25.0]
  kv: [10.0, 10.0]
  B: [20.0, 20.0]
  C: [100.0, 100.0]
  eta: [0.5, 0.5]
  u_tilde_ub: [1.0, 1.0]
  omega_max: [100.0, 100.0]
  # The augmented object: each arm commanded the box's a', its turn with
  # the orientation's gains. (With the paper's arm law the realised
  # u~_theta settles at 0.083 of the 5 rad/s^2 below here, 0.017 with this
  # law; two-joint arms, whose fingertips must turn with the box, reached
  # 1.31 with the paper's law.)
  augmented_object: true
  # The theta axis: given (the computed theta bound is derived for arms
  # whose task-space mass is constant).
  orientation: {kp: 100.0, kv: 20.0, B: 20.0, C: 100.0, eta: 0.5,
                u_tilde_ub: 5.0, omega_max: 100.0}
distributor:
  solver: active_set
  friction_safety_factor: 1.5
  min_normal_force: 1.0
  internal_force: [5.0, 0.0]
