# Base task 3: the first drone's path is crossed by two others at 90° (2 crossings for the first,
# 1 for each of the others, which are therefore assigned task 1).
name: task3
drones:
  - start: [-4.0, 0.0, 1.5]
    goal: [4.0, 0.0, 1.5]
  - start: [-2.0, -3.0, 1.5]
    goal: [-2.0, 3.0, 1.5]
  - start: [2.0, -3.0, 1.5]
    goal: [2.0, 3.0, 1.5]
