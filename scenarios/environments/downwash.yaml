# Downwash between drones (gym-pybullet-drones / DSL model, coefficients of models/cf2_aero.yaml).
# Use: --environment scenarios/environments/downwash.yaml, or paste under `environment:`.
downwash: {}
