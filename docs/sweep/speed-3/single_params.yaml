# single-task MTBO: recommendation of study 'single' (reduced scale)
per_task:
  0:
    m: 7
    T: 0.9684270838295923
    delta_opt: 0.01
  1:
    m: 7
    T: 1.2901410748064717
    delta_opt: 0.018192747981756817
  2:
    m: 7
    T: 1.099693070543055
    delta_opt: 0.14069912576654472
  3:
    m: 7
    T: 0.9658562931836323
    delta_opt: 0.01
  4:
    m: 7
    T: 1.1030959411017367
    delta_opt: 0.0705920069518758
  5:
    m: 7
    T: 0.9578865504208025
    delta_opt: 0.01
