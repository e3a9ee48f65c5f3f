# Mouille & Lottin: chopper-fed magnets with actuator inversion, shaft at 500 rad/s, tool force step
/**:
  ros__parameters:
    model: shaft
    rate_hz: 10000.0
    run_duration: 0.4
    rig:
      rotor_speed: 500.0
/**/plant:
  ros__parameters:
    amplifier: chopper
    v_max: 100.0
    start_at_equilibrium: true
    initial_position: [1.0e-4, -1.0e-4, 2.0e-4, -2.0e-4]
/**/controller:
  ros__parameters:
    law: digital_inversion
    fallback_law: digital_inversion
    digital_inversion:
      actuator: chopper
      supply_voltage: 100.0
/**/disturbance:
  ros__parameters:
    kind: step
    channel: force.z
    amplitude: 20.0
    start_time: 0.2
