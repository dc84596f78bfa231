name: default
machine: 'placeholder'
calibrated: '2026-12-16'
ipopt:
  iteration: 2.0e-4
  interval: 1.0e-5
  solve: 5.0e-4
  inner: 2.0e-4
  inner_row: 1.0e-6
  inner_var: 1.0e-6
qp:
  iteration: 2.0e-4
  interval: 1.0e-5
  solve: 1.0e-4
  row_work: 1.0e-9
  var_work: 1.0e-9
