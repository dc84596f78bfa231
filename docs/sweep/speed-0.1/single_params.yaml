# single-task MTBO: recommendation of study 'single' (reduced scale)
per_task:
  0:
    m: 7
    T: 1.6334603037787387
    delta_opt: 0.1873177128722583
  1:
    m: 5
    T: 1.5267897705676035
    delta_opt: 0.11335539512671879
  2:
    m: 4
    T: 1.3300251157551524
    delta_opt: 0.07908780970694908
  3:
    m: 4
    T: 1.1605607875485193
    delta_opt: 0.09902810863241326
  4:
    m: 5
    T: 1.8335009192899885
    delta_opt: 0.1702714418538196
  5:
    m: 5
    T: 1.8335009192899885
    delta_opt: 0.1702714418538196
