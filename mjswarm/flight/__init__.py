"""The vehicle and its physics: MJCF, scene, SE(3) control, the stepped swarm, disturbances."""
