# Rotor drag of the cf2 (Förster 2015, as in gym-pybullet-drones); no body drag.
drag: {}
