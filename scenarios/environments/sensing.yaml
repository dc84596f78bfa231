# Motion-capture-like state estimate and a lossy radio for the commits.
sensing:
  position_noise: 0.002      # m, std per axis
  velocity_noise: 0.02       # m/s, std per axis
  latency: 0.01              # s, age of the state the controller sees
  commit_delay: 0.05         # s, until the others see a published commit
  commit_drop: 0.05          # chance that a drone misses one published commit
