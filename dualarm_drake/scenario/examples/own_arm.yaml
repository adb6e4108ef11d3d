# Two arms of your own, from one URDF beside this file (two_link_arm.urdf:
# links of 0.6 m and 0.5 m), holding revolute_ramp's box along its path.
# The file is given by a relative path, read from this file's folder, so
# the scenario travels with its model: copy both, edit the URDF, run
#   dualarm-sim run own_arm.yaml --out runs/own_arm
# arm1 is arm0 mirrored about the path's middle (x = 0.15 m): its base at
# 0.15 + (0.15 - (-0.4)) = 0.7 m, turned 180 degrees about z, so that its
# chain points along -x at q = 0 and its fingertip presses the box's right
# face. The effort (200 N m), velocity (3 rad/s) and travel (+-2.9 rad)
# limits are the file's: the controller's load distribution keeps within
# the effort limits, and a path the limits cannot follow (or a hold they
# cannot make) is refused before the run, naming the file's limit.
name: own_arm
duration: 5.0
object:
  mass: 1.0
  size: [0.2, 0.2]
  initial_position: [0.0, 0.0]
arm0:
  kind: revolute
  directives:
  - add_model:
      name: left_arm
      file: file:two_link_arm.urdf
  - add_weld:
      parent: world
      child: left_arm::base
      X_PC:
        translation: [-0.4, 0.25, 0.0]
  fingertip_frame: tip
  elbow: up
  fingertip_radius: 0.02
arm1:
  kind: revolute
  directives:
  - add_model:
      name: right_arm
      file: file:two_link_arm.urdf
  - add_weld:
      parent: world
      child: right_arm::base
      X_PC:
        translation: [0.7, 0.25, 0.0]
        rotation: !Rpy { deg: [0.0, 0.0, 180.0] }
  fingertip_frame: tip
  elbow: up
  fingertip_radius: 0.02
reference:
  waypoints: [[0.0, 0.0], [0.3, 0.3]]
  segment_durations: [3.0]
controller:
  u_tilde_ub: [1.0, 1.0]
