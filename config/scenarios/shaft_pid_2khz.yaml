# Bias-current PID on the shaft tuned for realtime at 2 kHz: lift-off from the lower backup bearings at 500 rad/s, realistic amplifier and sensors, 50 N tool force step
/**:
  ros__parameters:
    model: shaft
    rate_hz: 2000.0
    run_duration: 60.0
    rig:
      rotor_speed: 500.0
/**/plant:
  ros__parameters:
    initial_position: [0.0, -0.4e-3, 0.0, 0.0]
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
      omega: 350.0
      integral_time: 0.2
      current_bandwidth: 2000.0
      voltage_limit: 100.0
/**/disturbance:
  ros__parameters:
    kind: step
    channel: force.z
    amplitude: -50.0
    start_time: 2.0
