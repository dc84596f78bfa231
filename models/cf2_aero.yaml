# Aerodynamic coefficients of the cf2 (Crazyflie 2.x), the one source of the numbers that
# mjswarm.flight.disturbances uses when a scenario's environment: block leaves a field null.
# Sources:
#   [G] utiasDSL/gym-pybullet-drones, gym_pybullet_drones/assets/cf2x.urdf <properties> and
#       envs/BaseAviary.py (_downwash, _drag, _groundEffect): the coefficients and model forms.
#   [Z] downwash experiments at the UTIAS Dynamic Systems Lab by SiQi Zhou (cited by [G]).
#   [F] J. Förster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", ETH, 2015.
#   [S] G. Shi et al., "Neural Lander", ICRA 2019 (ground-effect model form cited by [G]).
#   [R] spencerfolk/rotorpy, rotorpy/vehicles/crazyflie_params.py (parasitic drag c_D = 0).
#   [M] MIL-F-8785C / MIL-HDBK-1797 Dryden low-altitude scale lengths.

prop_radius: 0.0231348                       # m, propeller radius [G]
thrust_coeff_rpm: 3.16e-10                   # N/rpm², rotor thrust = k · rpm² (gives rotor speed) [G, F]
downwash: [2267.18, 0.16, -0.11]             # c1 N, c2 1, c3 m: F = c1 (r/4Δz)² exp(-½ (Δxy/(c2 Δz + c3))²) [G, Z]
downwash_range: 10.0                         # m, horizontal distance beyond which a wake is ignored [G]
downwash_min_width: 1.0e-4                   # m, floor on |c2 Δz + c3| (it crosses 0 at Δz = 0.69 m) [mjswarm]
downwash_min_dz: 0.1                         # m, floor on Δz in (r/4Δz)²: it diverges for side-by-side flight [mjswarm]
rotor_drag: [9.1785e-7, 9.1785e-7, 10.311e-7]  # kg/rad, body x, y, z: F_b = -k ⊙ v_b Σω [G, F]
body_drag: [0.0, 0.0, 0.0]                   # N/(m/s)², parasitic, body x, y, z: F_b = -c ⊙ v_b ‖v_b‖ [R]
ground_effect: 11.36859                      # Δf = f · C (r/4h)² per rotor at height h [G, S]
ground_effect_max_gain: 0.266666666666667    # Δf/f cap (= 4/15, the gain at [G]'s height clip) [G]
dryden_min_airspeed: 1.0                     # m/s, floor on V = |mean wind| of the Dryden filters [mjswarm]
