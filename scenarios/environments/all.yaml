# Every effect at once (the benchmark's "all on").
downwash: {}
wind:
  mean: [1.0, 0.5, 0.0]
  sigma: [0.3, 0.3, 0.15]
drag: {}
ground_effect: {}
sensing:
  position_noise: 0.002
  velocity_noise: 0.02
  latency: 0.01
  commit_delay: 0.05
  commit_drop: 0.05
