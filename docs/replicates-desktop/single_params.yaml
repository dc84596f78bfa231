# single-task MTBO: recommendation of study 'single' (reduced scale)
per_task:
  0:
    m: 6
    T: 1.0281830367175033
    delta_opt: 0.020426300241913872
  1:
    m: 6
    T: 1.1821372838752158
    delta_opt: 0.01
  2:
    m: 6
    T: 1.0032689663090493
    delta_opt: 0.01
  3:
    m: 7
    T: 1.0625774816691793
    delta_opt: 0.08380496167250535
  4:
    m: 6
    T: 1.0157747468501457
    delta_opt: 0.01
  5:
    m: 7
    T: 1.1520024854140372
    delta_opt: 0.01
