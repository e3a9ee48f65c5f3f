# Baloh et al. Fig. 3 (right): 0.8 N m, 2 Hz sine torque on the levitated beam, flux-product law
/**:
  ros__parameters:
    model: beam
    rate_hz: 10000.0
    run_duration: 1.5
/**/plant:
  ros__parameters:
    initial_flux: [0.0, 0.0]
/**/flux_estimator:
  ros__parameters:
    method: algebraic
/**/controller:
  ros__parameters:
    law: fl_flux_product
    fl_flux_product:
      epsilon: 1.0e-4
/**/disturbance:
  ros__parameters:
    kind: sine
    channel: torque.z
    amplitude: 0.8
    frequency: 2.0
