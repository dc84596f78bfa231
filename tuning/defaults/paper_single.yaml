# The paper's single-task MTBO parameters (Table 1): one θ per base task 0..5;
# each drone loads the θ of the base task its path crossings assign it (DESIGN §7).
per_task:
  0:
    m: 3
    T: 1.079
    delta_opt: 0.071
  1:
    m: 4
    T: 1.099
    delta_opt: 0.153
  2:
    m: 4
    T: 0.776
    delta_opt: 0.072
  3:
    m: 4
    T: 0.798
    delta_opt: 0.075
  4:
    m: 4
    T: 0.776
    delta_opt: 0.076
  5:
    m: 4
    T: 1.175
    delta_opt: 0.025
