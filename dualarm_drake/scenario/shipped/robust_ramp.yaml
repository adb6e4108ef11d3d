# The robust controller's test case (section 6, eqs 82-104):
# the paper's ramp (paper_ramp.yaml, Fig. 5) with a model error and a
# disturbance the controller does not know, and ut_ub (eq 92) computed from
# declared bounds by dualarm_drake.controller.uncertainty instead of being given.
# `dualarm-sim compare robust_ramp` runs it with controller.mode sat, sign
# and off; `dualarm-sim sweep robust_ramp` draws true plants within the
# uncertainty bounds below (README, "Robustness").
name: robust_ramp
# As paper_ramp: 10 s of ramp, then 2 s of hold.
duration: 12.0
# Seed of the sensors' noise (none here) and the base seed of a sweep's
# samples (sample i uses seed + i).
seed: 0
object:
  # m0, the plant's true box mass [kg]: 1/0.7 = 1.43 times the model's
  # (controller.model_object_mass), i.e. the model is 30 % light.
  mass: 1.0
  size: [0.2, 0.2]
  initial_position: [0.0, 0.0]
# The arms as in paper_ramp, modelled exactly (model_mass_scale 1) and
# without joint friction (joint_damping 0): the only model error is the
# box's mass, so that the bound below holds with the least conservatism.
arm0: {link1_mass: 2.0, link2_mass: 1.0, fingertip_radius: 0.02,
       model_mass_scale: 1.0, joint_damping: 0.0}
arm1: {link1_mass: 2.0, link2_mass: 1.0, fingertip_radius: 0.02,
       model_mass_scale: 1.0, joint_damping: 0.0}
contact:
  mu: 0.5
  model: point
  stiffness: 1.0e5
plant:
  # 1 kHz plant; the controller runs at the same rate (control_period
  # null), so omega_max * 0.001 <= 0.5 caps omega_max at 500 rad/s.
  time_step: 0.001
reference:
  # The paper's ramp: (0, 0) -> (10, 10) at 1 m/s per axis.
  waypoints: [[0.0, 0.0], [10.0, 10.0]]
  segment_durations: [10.0]
controller:
  mode: sat
  # TIRT and PD gains (eqs 3, 31, 35, 83) [1/s^2, 1/s]: raised from
  # paper_ramp's 25, 10 ((s + 5)^2) to 100, 20 ((s + 10)^2, still critically
  # damped). The TIRT answers the path's velocity step at each corner with
  # the lag x_r - x_t = v t exp(-sqrt(Kp) t): with (s + 5)^2 that is still
  # 6.7 mm per axis when the steady window opens (metrics.SETTLE_TIME = 1 s
  # after a corner) and it, not the robust loop, set the steady tracking
  # error; with (s + 10)^2 it is 0.05 mm. The price: the TIRT's peak
  # acceleration Kv |v| = 20 m/s^2 enters ut_ub (uncertainty.py), and the
  # arms' own PD loops are stiffer. Kp = C and Kv = B make eq 93 u = -rho.
  kp: [100.0, 100.0]
  kv: [20.0, 20.0]
  # Sliding surface (eq 87) as paper_ramp: s^2 + 20 s + 100 = (s + 10)^2,
  # critically damped. The boundary layer |s| <= phi then bounds the TIRT
  # error by phi / B = phi / 20 in peak frequency gain (dualarm_drake.experiments.compare).
  B: [20.0, 20.0]
  C: [100.0, 100.0]
  # eta, the reaching margin of eq 90 [m/s^2], as paper_ramp.
  eta: [0.5, 0.5]
  # Null: ut_ub is computed from the uncertainty bounds below
  # (dualarm_drake.controller.uncertainty.u_tilde_bound), about [10.6, 17.7] m/s^2 here.
  u_tilde_ub: null
  # omega_max [rad/s] (eq 103): paper_ramp's 100, a fifth of the 500 rad/s
  # the 1 kHz control rate allows, so that the layer's low-pass filter
  # (eq 100) stays well resolved by the sampling (10 ms time constant =
  # 10 samples). phi = (ut_ub + eta) / omega_max = [0.111, 0.182] m/s.
  omega_max: [100.0, 100.0]
  # The controller's box mass [kg] (f_d = m^0 (a' + g), eq 2): 0.7, 30 %
  # below the plant's object.mass of 1.0.
  model_object_mass: 0.7
distributor:
  friction_safety_factor: 1.5
  min_normal_force: 1.0
  internal_force: [5.0, 0.0]
  # Null: the tangential reserve comes from the arms' bounds
  # (uncertainty.tangential_margin), zero here as the arms are exact.
  tangential_margin: null
uncertainty:
  # eps0 >= |m^0 - m0| / m0 = |0.7 - 1.0| / 1.0 = 0.3: the true error sits
  # exactly on the bound (the admitted true masses are
  # [m^0/(1+eps0), m^0/(1-eps0)] = [0.54, 1.0] kg), the tightest bound that
  # still holds.
  object_mass_error: 0.3
  # The arms are modelled exactly (model_mass_scale 1): no arm error.
  arm_mass_error: 0.0
  # >= |disturbance.force| per axis [N]: the bound holds with equality.
  disturbance_force: [0.3, 0.3]
  # No joint friction in the plant (joint_damping 0) [N].
  joint_friction: 0.0
disturbance:
  # A constant force on the box the controller does not know: 0.3 N right
  # and 0.3 N down, i.e. 0.3 m/s^2 per axis on the 1 kg box, well inside
  # ut_ub, and adding to the mass error along y (the box is heavier and is
  # pushed down).
  kind: constant
  force: [0.3, -0.3]
sensors:
  # Noise-free joint readings, as paper_ramp: the comparison isolates the
  # model error and the disturbance.
  position_noise: 0.0
  velocity_noise: 0.0
