# Base task 1: two paths crossing at 90° at the origin (1 crossing each).
name: task1
drones:
  - start: [-4.0, 0.0, 1.5]
    goal: [4.0, 0.0, 1.5]
  - start: [0.0, -4.0, 1.5]
    goal: [0.0, 4.0, 1.5]
