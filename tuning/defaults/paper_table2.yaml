# The paper's Table 2: mean mission time T_m (s) over 3 random r = 10 m circle scenarios x 5 trials
# per swarm size, for its average-task and single-task parameter sets (Table 1). The report of
# python -m tuning.reproduce sets these beside the values flown here. No confidence intervals or
# success rates are reported in the paper.
mission_time:
  average:
    2: 10.03
    4: 11.44
    6: 11.93
    8: 12.94
    10: 14.20
    12: 14.08
  single:
    2: 10.16
    4: 11.52
    6: 11.77
    8: 12.21
    10: 13.03
    12: 11.86
