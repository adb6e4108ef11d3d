# The paper's method on two planar arms of two revolute joints each (links
# of 0.5 and 0.45 m), holding the 1 kg box by contact and friction alone
# and carrying it up a 0.3 m diagonal ramp in 3 s, then holding it (the
# paper's ramp then hold, scaled to the arms' reach). J_i(q), H_i(q),
# C_i(q, qd) qd and g_i(q) are read off the controller plant every step
# (eq 31 in general form), and the energy's Hessian blockdiag(J_i J_i^T)
# changes along the path.
#
# Geometry: each base sits level with the path's middle, 0.3 m to the side
# of the start's fingertip, so that along the ramp each fingertip stays
# between 0.23 and 0.50 m from its base, well inside the reach [0.05,
# 0.95] m: the elbows stay bent (manipulability L1 L2 |sin q2| between 0.10
# and 0.20 m^2, five times safety.min_manipulability) and the joints far
# from their limits. The elbows point up, away from the box's path.
name: revolute_ramp
duration: 5.0
seed: 0
object:
  mass: 1.0
  size: [0.2, 0.2]
  initial_position: [0.0, 0.0]
arm0:
  kind: revolute
  link_lengths: [0.5, 0.45]
  link_masses: [1.5, 1.0]
  base_position: [-0.3, 0.15]
  base_angle: 0.0
  elbow: up
  fingertip_radius: 0.02
  joint_lower: -3.1
  joint_upper: 3.1
arm1:
  kind: revolute
  link_lengths: [0.5, 0.45]
  link_masses: [1.5, 1.0]
  base_position: [0.6, 0.15]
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
