# Planning data of the bundled puma560, read by drake_topt.robot_data (planner, study and CLI).
#
# Provenance of the model, printed in the study's report.
description: >-
  PUMA 560 with published kinematics, masses, inertias, rotor inertias, gear ratios, friction
  and torque limits (Armstrong, Khatib, Burdick 1986; Corke, Armstrong-Helouvry 1994); the
  drive (joint springs, gains) is an estimate (models/puma560/README.md).
# Smooth plan (Section V): the paper gives acceleration limits for its M-16iB only; these are
# half of them (rad/s^2, joint_1 .. joint_6), for this smaller, slower arm. Linear ramp and
# lambda as in the paper.
smooth:
  acceleration_limits: [30.0, 30.0, 30.0, 15.0, 15.0, 15.0]
  acceleration_ramp: !LinearRamp {s_lo: 0.02, s_hi: 0.98}
  jerk_weight: 0.02
# The study's third plan: hard joint jerk limits (rad/s^3, joint_1 .. joint_6), 20 x the smooth
# plan's acceleration limits per second, with no ramp and no penalty (a jerk limit joins rest with
# q'' = 0 by itself).
jerk_limited:
  jerk_limits: [600.0, 600.0, 600.0, 300.0, 300.0, 300.0]
# The default Cartesian path (standard DH, tool0 = DH frame 6, its z axis is the approach
# direction): a sweep in front of the arm over J1 = -40..40 deg at z = 0.51-0.68 m, the tool
# pointing forward and down (roll near -pi, yaw following J1). Waypoints are the FK of the joint
# configurations (-40, 25, -165, -20, -50, -20), (-20, 40, -180, 0, -60, 0),
# (0, 30, -160, 15, -45, 20), (20, 45, -175, 25, -55, 10), (40, 25, -160, 0, -40, -10) deg,
# rounded.
cartesian_path:
  positions:  # m, world frame
    - [0.40, -0.53, 0.51]
    - [0.51, -0.34, 0.61]
    - [0.69, -0.15, 0.60]
    - [0.64, 0.07, 0.68]
    - [0.62, 0.32, 0.54]
  rpy:  # rad, roll-pitch-yaw of tool0 in the world frame
    - [-3.0, -0.27, 3.02]
    - [-3.14, -0.35, 2.79]
    - [-3.35, 0.0, 2.62]
    - [-3.45, -0.18, 3.08]
    - [-3.13, 0.09, 4.02]
  q_seed_deg: [-40.0, 25.0, -165.0, -20.0, -50.0, -20.0]  # IK seed selecting the branch, deg
