# Base task 5: six drones on a circle of radius 4 m at 60° spacing, each flying to its antipode.
# All six diameters pass through the origin (5 crossings each); drones k and k+3 fly the same
# diameter in opposite directions (a colinear overlap, which counts). 3.4641016151377544 = 2√3.
name: task5
drones:
  - start: [4.0, 0.0, 1.5]
    goal: [-4.0, 0.0, 1.5]
  - start: [2.0, 3.4641016151377544, 1.5]
    goal: [-2.0, -3.4641016151377544, 1.5]
  - start: [-2.0, 3.4641016151377544, 1.5]
    goal: [2.0, -3.4641016151377544, 1.5]
  - start: [-4.0, 0.0, 1.5]
    goal: [4.0, 0.0, 1.5]
  - start: [-2.0, -3.4641016151377544, 1.5]
    goal: [2.0, 3.4641016151377544, 1.5]
  - start: [2.0, -3.4641016151377544, 1.5]
    goal: [-2.0, 3.4641016151377544, 1.5]
