# single-task MTBO: recommendation of study 'single' (reduced scale)
per_task:
  0:
    m: 4
    T: 1.1409455334210878
    delta_opt: 0.12911569115482438
  1:
    m: 4
    T: 1.2720651416166477
    delta_opt: 0.04840033193153536
  2:
    m: 5
    T: 1.8719484355149614
    delta_opt: 0.050106632256102096
  3:
    m: 4
    T: 1.1409455334210878
    delta_opt: 0.12911569115482438
  4:
    m: 7
    T: 1.5151586224334053
    delta_opt: 0.2
  5:
    m: 5
    T: 1.8719484355149614
    delta_opt: 0.050106632256102096
