# single-task MTBO: recommendation of study 'single' (paper scale)
per_task:
  0:
    m: 7
    T: 0.9879937423867782
    delta_opt: 0.1328958243015494
  1:
    m: 7
    T: 1.251900505981432
    delta_opt: 0.0689148821214579
  2:
    m: 7
    T: 0.9959816335340901
    delta_opt: 0.10168777797421481
  3:
    m: 7
    T: 0.9572940994232442
    delta_opt: 0.12996904498221207
  4:
    m: 7
    T: 1.5559697067825542
    delta_opt: 0.08474862540825968
  5:
    m: 7
    T: 1.2439010552736693
    delta_opt: 0.06741167872302928
