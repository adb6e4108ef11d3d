# paper_ramp with the box free to turn (beyond the paper, whose section 2
# assumes it never rotates): the box rides on a planar joint (x, y, theta),
# held by contact and friction alone. The distributor balances the moment
# too (G f = [f_d; m_d], distributor.moment_balance defaults to true for a
# free box), the orientation has its own TIRT and sliding controller, and
# theta is read from the object pose sensor.
name: free_ramp
duration: 12.0
seed: 0
object:
  mass: 1.0
  size: [0.2, 0.2]
  initial_position: [0.0, 0.0]
  rotation: free
arm0: {link1_mass: 2.0, link2_mass: 1.0, fingertip_radius: 0.02}
arm1: {link1_mass: 2.0, link2_mass: 1.0, fingertip_radius: 0.02}
contact:
  mu: 0.5
  model: point
  stiffness: 1.0e5
plant:
  time_step: 0.001
reference:
  waypoints: [[0.0, 0.0], [10.0, 10.0]]
  segment_durations: [10.0]
controller:
  mode: sat
  kp: [25.0, 25.0]
  kv: [10.0, 10.0]
  B: [20.0, 20.0]
  C: [100.0, 100.0]
  eta: [0.5, 0.5]
  u_tilde_ub: [1.0, 1.0]
  omega_max: [100.0, 100.0]
  # The theta axis: its TIRT (eq 83), m_d = I0 a'_theta and sliding law;
  # its ut_ub computed from the bounds (uncertainty.u_tilde_bounds:
  # 4.5 rad/s^2 here, mostly the arms' inertia seen through the lever arms).
  orientation: {kp: 100.0, kv: 20.0, B: 20.0, C: 100.0, eta: 0.5,
                u_tilde_ub: null, omega_max: 100.0}
distributor:
  solver: active_set
  friction_safety_factor: 1.5
  min_normal_force: 1.0
  internal_force: [5.0, 0.0]
