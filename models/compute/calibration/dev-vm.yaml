# Coefficients of one CCP iteration's cost on the calibration machine, shared by the shipped
# onboard-computer profiles (models/compute/*.yaml add their speed ratio to these).
# python -m mjswarm.calibrate on the development machine (2 cores, shared with other work),
# fitted on 924 CCP iterations (m = 2..7, 0..11 neighbours, both backends);
# benchmarks/compute.py checks them against held-out encounters (35 of 36 sizes within ±25 %).
machine: '2-core x86_64 cloud VM, no GPU (the mjswarm development machine)'
calibrated: '2026-12-16'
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
# socp: added on 2026-12-17 by `python -m mjswarm.calibrate --extend` on this file (1,387 CCP
# iterations, every backend), in this file's time units: scaled by the median ratio of the ipopt
# and qp charges above to those fitted in the same run (so socp costs, relative to them, what it
# costs on the machine today).
socp:
  iteration: 3.235804e-04  # s per CCP iteration
  interval: 7.304058e-06  # s per neighbour interval
  solve: 1.585586e-20  # s per Clarabel call
  inner: 3.989608e-21  # s per Clarabel iteration
  inner_row: 8.012715e-07  # s per Clarabel iteration and constraint row
  inner_var: 1.206000e-07  # s per Clarabel iteration and variable
