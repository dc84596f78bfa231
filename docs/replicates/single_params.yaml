# single-task MTBO: recommendation of study 'single' (reduced scale)
per_task:
  0:
    m: 6
    T: 1.3151382548853539
    delta_opt: 0.2
  1:
    m: 6
    T: 1.2210182986813662
    delta_opt: 0.2
  2:
    m: 6
    T: 1.280828097112786
    delta_opt: 0.2
  3:
    m: 6
    T: 1.1982645758194106
    delta_opt: 0.2
  4:
    m: 4
    T: 1.8126657235921602
    delta_opt: 0.2
  5:
    m: 6
    T: 1.7486033340482832
    delta_opt: 0.14072139095537764
