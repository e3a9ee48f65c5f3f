# Tsiotras et al. Fig. 2: zero-bias bearing, Praly-type clf law (19), k1 = 10000, k2 = 200, p = 1, alpha = 3/4, beta = 1
/**:
  ros__parameters:
    model: zero_bias
    rate_hz: 10000.0
    run_duration: 0.3
/**/plant:
  ros__parameters:
    unidirectional: true
    initial_position: [0.2e-3]
    initial_flux: [0.0, 0.0]
/**/controller:
  ros__parameters:
    law: clf_praly
    clf_praly:
      k1: 10000.0
      k2: 200.0
      p: 1
      alpha: 0.75
      beta: 1.0
      gamma: 30.0
