# Bias-current PID baseline on the beam: lift-off from A1, realistic amplifier and sensors, 0.3 N m load step
/**:
  ros__parameters:
    model: beam
    rate_hz: 10000.0
    run_duration: 1.0
/**/plant:
  ros__parameters:
    initial_position: [-0.008]
    v_max: 50.0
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
      omega: 150.0
      voltage_limit: 50.0
/**/disturbance:
  ros__parameters:
    kind: step
    channel: torque.z
    amplitude: 0.3
    start_time: 0.5
