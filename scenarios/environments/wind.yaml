# A 1.1 m/s breeze with light Dryden gusts (MIL-F-8785C scale lengths at 1.5 m); seeded by the
# mission seed. Wind acts through drag, so drag is on with the vehicle's coefficients.
wind:
  mean: [1.0, 0.5, 0.0]      # m/s, world frame
  sigma: [0.3, 0.3, 0.15]    # m/s, gust standard deviations u, v, w
