# de Queiroz & Dawson Sec. V: backstepping, parameters (42), gains (43), y_d = 0.5 e^-t mm, y(0) = -0.2 mm
/**:
  ros__parameters:
    model: disk
    rate_hz: 10000.0
    run_duration: 3.0
/**/plant:
  ros__parameters:
    initial_position: [0.0, -0.2e-3]
/**/controller:
  ros__parameters:
    law: backstepping
    setpoint: [0.0, 0.0]
    decay_amplitude: [0.0, 0.5e-3]
    decay_rate: 1.0
    backstepping:
      alpha: 2.0
      ks: 5.0
      ke: 10.0
      gamma0: 0.6
