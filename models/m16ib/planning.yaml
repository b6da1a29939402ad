# Planning data of the bundled m16ib, read by drake_topt.robot_data (planner, study and CLI).
#
# Provenance of the model, printed in the study's report.
description: >-
  FANUC M-16iB/20-class arm: kinematics, joint limits, joint speeds and torque limits are
  published figures; masses, inertias, friction, rotor inertias and the drive are estimates
  (models/m16ib/README.md). It does not predict the real robot.
# The paper's Section V for this arm: joint acceleration limits (rad/s^2, joint_1 .. joint_6),
# the linear ramp (s_lo, s_hi) and the total-jerk weight lambda (s per unit of normalized
# acceleration change), eqs. (13)-(15).
smooth:
  acceleration_limits: [60.0, 60.0, 60.0, 30.0, 30.0, 30.0]
  acceleration_ramp: !LinearRamp {s_lo: 0.02, s_hi: 0.98}
  jerk_weight: 0.02
# The study's third plan: hard joint jerk limits (rad/s^3, joint_1 .. joint_6), 20 x the smooth
# plan's acceleration limits per second, with no ramp and no penalty (a jerk limit joins rest with
# q'' = 0 by itself).
jerk_limited:
  jerk_limits: [1200.0, 1200.0, 1200.0, 600.0, 600.0, 600.0]
# The default Cartesian path (the paper's Fig. 1 kind): flange tool0 (its x axis is the approach
# direction) sweeps at 0.92-1.12 m from the J1 axis over J1 = -36..35 deg, dipping from
# z = 1.30 m to 1.02 m and rising again, the tool pointing 40-63 deg down and turning with the
# sweep. Elbow up, wrist not flipped (J5 about -35..-44 deg), well inside the joint limits.
cartesian_path:
  positions:  # m, world frame, one row per waypoint
    - [0.778, -0.545, 1.30]
    - [0.987, -0.359, 1.12]
    - [1.116, -0.098, 1.02]
    - [1.064, 0.188, 1.10]
    - [0.906, 0.423, 1.30]
    - [0.754, 0.528, 1.20]
  rpy:  # rad, roll-pitch-yaw of tool0 in the world frame
    - [0.0, 0.7, -0.45]
    - [0.3, 0.95, -0.2]
    - [0.1, 1.1, 0.05]
    - [-0.3, 0.9, 0.3]
    - [-0.4, 0.7, 0.5]
    - [-0.1, 0.8, 0.65]
  q_seed_deg: [-36.0, -1.0, -4.0, -12.0, -39.0, 16.0]  # IK seed selecting the branch, deg
