# Bias-current PID baseline on the zero-bias rig (biased here): lift-off from the backup bearing, realistic sensors, 50 N load step
/**:
  ros__parameters:
    model: zero_bias
    rate_hz: 10000.0
    run_duration: 1.0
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
/**/controller:
  ros__parameters:
    law: pid
    pid:
      voltage_limit: 100.0
/**/disturbance:
  ros__parameters:
    kind: step
    channel: force.x
    amplitude: 50.0
    start_time: 0.5
