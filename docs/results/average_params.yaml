# average MTBO: recommendation of study 'average' (paper scale)
params:
  m: 7
  T: 1.1629126949833453
  delta_opt: 0.07799037356281181
