# A parameter the FMU does not have, with the closest name.
# expect 1: units.valve.parameters.K_thta: 'K_thta' is not a parameter of builtin: ValveController (parameters: K_F, K_dtheta, K_theta, f_vel, v_max); did you mean 'K_theta'?
name: unknown_parameter
duration_s: 1
units:
  valve:
    builtin: ValveController
    rate: 1000
    inputs: {theta: 0.0, theta_c: 0.0, force: 0.0}
    parameters:
      K_thta: 2.0         # <- 1
