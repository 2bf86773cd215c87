# An input that nothing drives (every input must be connected or held constant).
# expect 1: units.valve: input 'force' is not connected; connect it or hold it under inputs: {force: value}
name: unconnected_input
duration_s: 1
units:
  joint: {builtin: HydraulicJoint, rate: 1000}
  valve: {builtin: ValveController, rate: 1000, inputs: {theta_c: 1.0}}   # <- 1
connections:
  - valve.valve_cmd -> joint.valve_cmd
  - joint.theta -> valve.theta
