# Crazyflie 2.1-class quadrotor: the one source of truth for the vehicle (DESIGN §2).
# Both models/cf2.xml (`python -m mjswarm.vehicle --write`) and the controller's allocation
# matrix are derived from this file, so they cannot disagree.
#
# Body frame: x forward, y left, z up (FLU). Rotor order is the Crazyflie firmware's:
# M1 front-right, M2 back-right, M3 back-left, M4 front-left.
# Sources:
#   [F] J. Förster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", ETH, 2015.
#   [B] Bitcraze crazyflie-firmware, power_distribution_quadrotor.c (arm length, thrust-to-torque,
#       motor mixing signs) and the Crazyflie 2.1 datasheet (take-off weight, max thrust).
#   [D] mjswarm DESIGN §2 (the rounded values used here).
#   [E] chosen for the export: the planner's default limits (2 m/s, 3 m/s²) with room for the refit.

name: cf2
mass: 0.034                                 # kg, take-off mass with battery [F, D]
inertia: [16.5717e-6, 16.6556e-6, 29.2617e-6]  # kg·m², principal Ixx, Iyy, Izz about the CoM [F]
arm: 0.0325                                 # m, |x| = |y| of every rotor centre (46 mm / √2) [B]
rotor_z: 0.0                                # m, rotor plane height above the CoM [D]
thrust_min: 0.0                             # N per rotor, motors only push [D]
thrust_max: 0.15                            # N per rotor, ≈ 1.8 × hover thrust in total [B, D]
yaw_torque_coeff: 0.006                     # m, reaction torque / thrust (firmware 0.005964552) [B, D]
motor_order: [front_right, back_right, back_left, front_left]   # M1..M4 [B]
yaw_signs: [-1, 1, -1, 1]                   # sign of each rotor's yaw torque on the body, M1..M4 [B]
motor_tau: 0.03                             # s, first-order motor lag time constant (optional) [F, D]
collision_half_size: [0.05, 0.05, 0.015]    # m, half-extents of the collision box (frame + props)
# Flight envelope of a trajectory sent to the vehicle (python -m mjswarm.export checks against it).
speed_max: 3.0                              # m/s, a chosen envelope, not a measured top speed [E]
accel_max: 6.0                              # m/s², needs ‖a + g‖·mass = 0.39 N of 4 × 0.15 N [E]
