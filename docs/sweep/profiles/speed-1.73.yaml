# Written by python -m tuning.reproduce --sweep: the compute sweep's onboard computer at this speed (kept once written).
name: 'speed-1.73'
machine: '2-core x86_64 cloud VM, no GPU (the mjswarm development machine)'
calibrated: '2026-12-16'
speedup: 1.73  # onboard computer / calibration machine, speed ratio
stands_for: 'an onboard computer 1.73× the calibration machine (compute sweep)'
source: "the calibration of the shipped profile 'orin-nano' with its speed ratio replaced by 1.73"
ipopt:
  iteration: 1.445968e-11  # s per CCP iteration
  interval: 6.552032e-05  # s per neighbour interval
  solve: 1.576020e-03  # s per Ipopt call
  inner: 1.667015e-18  # s per Ipopt iteration
  inner_row: 5.576444e-06  # s per Ipopt iteration and constraint row
  inner_var: 7.939569e-07  # s per Ipopt iteration and variable
qp:
  iteration: 2.896841e-04  # s per CCP iteration
  interval: 1.201999e-05  # s per neighbour interval
  solve: 5.543286e-04  # s per DAQP call (working-set round)
  row_work: 1.385706e-09  # s per row × variable² of a DAQP call
  var_work: 1.758192e-09  # s per variable³ of a DAQP call
