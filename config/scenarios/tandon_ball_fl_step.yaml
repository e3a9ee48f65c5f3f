# Tandon et al. Sec. IV: explicit feedback linearization of the maglev ball, 0.5 mm position step
/**:
  ros__parameters:
    model: ball
    rate_hz: 10000.0
    run_duration: 0.5
/**/plant:
  ros__parameters:
    start_at_equilibrium: true
/**/controller:
  ros__parameters:
    law: explicit_fl
    setpoint: [0.01]
    setpoint_step: [0.5e-3]
    setpoint_step_time: 0.05
    explicit_fl:
      poles: [-30.0, -30.0, -30.0]
