# average, independent GPs: recommendation of study 'independent' (reduced scale)
params:
  m: 4
  T: 1.437643575122411
  delta_opt: 0.1521997018215416
