# PID on the maglev ball tuned for realtime at 1 kHz (holds at 500 Hz .. 2 kHz): lift-off from 20 mm to 10 mm, 0.1 N load step
/**:
  ros__parameters:
    model: ball
    rate_hz: 1000.0
    run_duration: 60.0
/**/plant:
  ros__parameters:
    initial_position: [0.02]
    v_max: 30.0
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
    setpoint: [0.01]
    pid:
      omega: 40.0
      integral_time: 0.2
      current_bandwidth: 400.0
      voltage_limit: 30.0
/**/disturbance:
  ros__parameters:
    kind: step
    channel: force.x
    amplitude: 0.1
    start_time: 2.0
