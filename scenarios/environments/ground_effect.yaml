# Extra rotor thrust near the floor (gym-pybullet-drones, after Shi et al. 2019).
ground_effect: {}
