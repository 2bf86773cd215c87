# Connected ports of different physical units (a force into a position input).
# expect 1: connections[1]: unit mismatch: 'joint.force' is in N, 'valve.theta' in rad
name: unit_mismatch
duration_s: 1
units:
  joint: {builtin: HydraulicJoint, rate: 1000}
  valve: {builtin: ValveController, rate: 1000, inputs: {theta_c: 1.0, force: 0.0}}
connections:
  - valve.valve_cmd -> joint.valve_cmd
  - joint.force -> valve.theta        # <- 1
