# PID baseline on the maglev ball around its hover current: lift-off from the support at 20 mm to 10 mm, 0.1 N load step
/**:
  ros__parameters:
    model: ball
    rate_hz: 10000.0
    run_duration: 1.5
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
/**/controller:
  ros__parameters:
    law: pid
    setpoint: [0.01]
    pid:
      omega: 40.0
      integral_time: 0.2
      voltage_limit: 30.0
/**/disturbance:
  ros__parameters:
    kind: step
    channel: force.x
    amplitude: 0.1
    start_time: 1.0
