# Base task 0 (DESIGN §7, paper Fig. base tasks): one drone alone, no crossings.
name: task0
drones:
  - start: [-4.0, 0.0, 1.5]
    goal: [4.0, 0.0, 1.5]
