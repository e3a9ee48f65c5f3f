# Bias-current PID on the zero-bias rig (biased here) tuned for realtime at 1 kHz: lift-off from the backup bearing, realistic sensors, 50 N load step
/**:
  ros__parameters:
    model: zero_bias
    rate_hz: 1000.0
    run_duration: 60.0
    rig:
      resistance: 0.5
/**/plant:
  ros__parameters:
    initial_position: [-0.45e-3]
    v_max: 100.0
    b_sat: 1.2
    noise_position: 1.0e-6
    noise_velocity: 1.0e-4
    noise_current: 1.0e-3
    quant_position: 1.0e-7
    quant_current: 1.0e-3
    computation_delay: true
    watchdog_ms: 100.0
/**/controller:
  ros__parameters:
    law: pid
    pid:
      omega: 160.0
      integral_time: 0.2
      bias_flux_density: 0.2
      current_bandwidth: 800.0
      voltage_limit: 100.0
/**/disturbance:
  ros__parameters:
    kind: step
    channel: force.x
    amplitude: 50.0
    start_time: 2.0
