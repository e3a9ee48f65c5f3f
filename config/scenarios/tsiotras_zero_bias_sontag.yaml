# Tsiotras et al. Fig. 5: zero-bias bearing, Sontag's formula (5) with the clf (18), k1 = 10000, k2 = 200, p = 1, beta = 1, q = 1e10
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
    law: clf_sontag
    clf_sontag:
      k1: 10000.0
      k2: 200.0
      p: 1
      alpha: 0.75
      beta: 1.0
      q: 1.0e+10
