# single-task MTBO: recommendation of study 'single' (reduced scale)
per_task:
  0:
    m: 5
    T: 1.0525678325501682
    delta_opt: 0.01
  1:
    m: 5
    T: 1.0455747055934648
    delta_opt: 0.01
  2:
    m: 5
    T: 1.0455747055934648
    delta_opt: 0.01
  3:
    m: 5
    T: 1.0525678325501682
    delta_opt: 0.01
  4:
    m: 5
    T: 1.9003038855889582
    delta_opt: 0.01
  5:
    m: 6
    T: 2.0
    delta_opt: 0.059343831795909435
