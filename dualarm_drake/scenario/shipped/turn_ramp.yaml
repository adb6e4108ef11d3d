# free_ramp while the box also turns from 0 to pi/6 over the 10 s ramp,
# then holds: the fingertips follow their contact points on the turning
# faces (ArmActuation, fingertip_target).
name: turn_ramp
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
  # The theta axis: its TIRT (eq 83), m_d = I0 a'_theta and sliding law;
  # its ut_ub computed from the bounds (uncertainty.u_tilde_bounds: 9.21
  # rad/s^2 here: the arms' inertia seen through the lever arms, and their
  # own turning gains (25, 10) against the orientation's (100, 20) while
  # the TIRT lags the turn's start and end).
  orientation: {kp: 100.0, kv: 20.0, B: 20.0, C: 100.0, eta: 0.5,
                u_tilde_ub: null, omega_max: 100.0}
distributor:
  solver: active_set
  friction_safety_factor: 1.5
  min_normal_force: 1.0
  internal_force: [5.0, 0.0]
