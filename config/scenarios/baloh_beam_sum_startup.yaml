# Baloh et al. Fig. 2 (left): start-up from rest leaning on A1, zero flux, flux-sum law r = 0.4 T
/**:
  ros__parameters:
    model: beam
    rate_hz: 10000.0
    run_duration: 0.3
/**/plant:
  ros__parameters:
    initial_position: [-0.008]
    initial_flux: [0.0, 0.0]
/**/flux_estimator:
  ros__parameters:
    method: algebraic
/**/controller:
  ros__parameters:
    law: fl_flux_sum
    fl_flux_sum:
      bias: 0.4
