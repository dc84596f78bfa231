# Base task 2: a head-on swap along the x axis (1 crossing each, antiparallel colinear overlap).
name: task2
drones:
  - start: [-4.0, 0.0, 1.5]
    goal: [4.0, 0.0, 1.5]
  - start: [4.0, 0.0, 1.5]
    goal: [-4.0, 0.0, 1.5]
