# Drive data for the bundled PUMA 560 (flexible-joint simulation).  ESTIMATES, not published
# figures: see README.md, section "Drive data (estimates)".
# Lists are per joint, joint_1 .. joint_6.  Motor angle theta = gear_ratio * q (rad, motor side).
#
# Joint spring between gear output and link (N m/rad, link side): locked-motor resonance
# 12.8-15 Hz for J1-J3 along the default path; 50, 50, 20 N m/rad for the wrist (27-113 Hz).
stiffness: [19810.0, 13330.0, 3209.0, 50.0, 50.0, 20.0]
# Damping of that spring (N m s/rad, link side): 5 % of critical at the largest link inertia.
damping: [26.27, 17.69, 3.405, 0.02998, 0.01792, 0.002828]
# Rotor inertia Jm (kg m^2, motor side); equals drake:rotor_inertia in puma560.urdf (published).
motor_inertia: [2.0e-4, 2.0e-4, 2.0e-4, 3.3e-5, 3.3e-5, 3.3e-5]
# Motor viscous friction (N m s/rad, motor side); 0: the published B is carried on the link side.
motor_viscous: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
# PID on theta (motor side): kp = J_d w^2, kd = 2 J_d w, ki = kp w / 5 with
# J_d = Jm + max J_link / r^2 and w = 2 pi 10 Hz (J1-J3), 2 pi 15 Hz (J4-J6).
kp: [4.298, 1.586, 1.284, 0.2959, 0.2942, 0.2932]   # N m/rad, motor side
kd: [0.1368, 0.05049, 0.04087, 0.006279, 0.006244, 0.006222]   # N m s/rad, motor side
ki: [54.02, 19.93, 16.14, 5.577, 5.546, 5.526]   # N m/(rad s), motor side
