# Base task 4: two swaps, along x and along y (3 crossings each: the swap partner head-on and the
# two drones of the other swap at the origin).
name: task4
drones:
  - start: [-4.0, 0.0, 1.5]
    goal: [4.0, 0.0, 1.5]
  - start: [4.0, 0.0, 1.5]
    goal: [-4.0, 0.0, 1.5]
  - start: [0.0, -4.0, 1.5]
    goal: [0.0, 4.0, 1.5]
  - start: [0.0, 4.0, 1.5]
    goal: [0.0, -4.0, 1.5]
