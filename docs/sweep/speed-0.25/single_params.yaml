# single-task MTBO: recommendation of study 'single' (reduced scale)
per_task:
  0:
    m: 5
    T: 1.085532323092702
    delta_opt: 0.19981541291614105
  1:
    m: 7
    T: 1.3994842262605889
    delta_opt: 0.09849233239545645
  2:
    m: 5
    T: 1.2305342006180853
    delta_opt: 0.051775377189571405
  3:
    m: 5
    T: 1.2120284983429581
    delta_opt: 0.04940915349437383
  4:
    m: 5
    T: 1.2769334838289392
    delta_opt: 0.04813512380985343
  5:
    m: 5
    T: 1.3595384065781193
    delta_opt: 0.12120573898433847
