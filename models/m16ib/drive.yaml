# Drive data for the bundled m16ib (flexible-joint simulation).  ESTIMATES, not published
# figures: see README.md, section "Drive data", for how each number was chosen and for the
# resulting resonance frequencies and closed-loop poles.
# Lists are per joint, joint_1 .. joint_6.  Motor angle theta = gear_ratio * q (rad, motor
# side); gear ratios are the ones in m16ib.urdf (tau_max / u_max).
#
# Joint spring between gear output and link (N m/rad, link side).
stiffness: [250000.0, 250000.0, 80000.0, 5500.0, 6200.0, 4500.0]
# Damping of that spring (N m s/rad, link side); 5 % of critical at the home pose.
damping: [206.0, 369.0, 82.8, 2.13, 1.46, 0.274]
# Rotor inertia (kg m^2, motor side); equals drake:rotor_inertia in m16ib.urdf.
motor_inertia: [1.0e-3, 1.0e-3, 8.0e-4, 2.0e-4, 6.0e-5, 6.0e-5]
# Motor viscous friction (N m s/rad, motor side); 0: the friction lives on the link side
# (URDF <dynamics damping/friction>).
motor_viscous: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
# PID gains of a digital servo at 1 kHz (README.md, "PID gains"): J4 and J5 are designed for
# 6 Hz and 15 Hz instead of 20 Hz, because their kd / J_m (2595 and 1038 1/s at 20 Hz) is too
# fast for a 1 ms sample with a one-sample delay (the sampled loop was unstable).
# PID proportional gain on theta (N m/rad, motor side).
kp: [35.3, 28.6, 8.65, 2.93, 2.20, 1.28]
# PID derivative gain on theta_dot (N m s/rad, motor side).
kd: [0.935, 0.758, 0.23, 0.156, 0.0467, 0.0204]
# PID integral gain on the integral of the theta error (N m/(rad s), motor side).
ki: [532.0, 431.0, 130.0, 22.1, 41.5, 32.2]
