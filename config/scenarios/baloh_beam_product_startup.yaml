# Baloh et al. Fig. 2 (right): start-up from rest leaning on A1, zero flux, flux-product law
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
    law: fl_flux_product
    fl_flux_product:
      epsilon: 1.0e-4
