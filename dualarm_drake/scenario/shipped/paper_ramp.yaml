# The paper's experiment (section 6, Fig. 5): the box follows the straight
# line from (0, 0) to (10, 10) at constant velocity (1 m/s per axis, 10 s),
# then holds. The paper gives no masses, gains or friction values; these
# are ours (README, "Scenarios", the paper_ramp column).
name: paper_ramp
duration: 12.0
seed: 0
object:
  mass: 1.0
  size: [0.2, 0.2]
  initial_position: [0.0, 0.0]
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
distributor:
  solver: active_set
  friction_safety_factor: 1.5
  min_normal_force: 1.0
  internal_force: [5.0, 0.0]
