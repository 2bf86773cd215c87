# yaml-language-server: $schema=scenario.schema.json
# Demo: one hydraulic elbow (HydraulicJoint FMU) under its valve controller
# (ValveController FMU, eq. (1) of seed 000) at 1 kHz, following a 120 Hz
# position command from a CSV file. The proportional gain is worn to a quarter
# of the elbow preset (6 -> 1.5 1/rad, the wear of seed 000 section V), and a
# P-type ILC (section IV-A) learns the command over a few trials.
#   cosim check scenarios/demo_joint.yaml
#   cosim run scenarios/demo_joint.yaml --out runs/demo_joint
name: demo_joint
description: one worn elbow joint learning its command by P-type ILC
seed: 7
duration_s: 2.5

units:
  joint:
    builtin: HydraulicJoint        # elbow preset = the FMU defaults
    rate: 1000
    parameters:
      theta0: 1.0                  # start at rest on the command's first value, rad
  valve:
    builtin: ValveController
    rate: 1000
    parameters:
      K_theta: 1.5                 # 1/rad, a quarter of the elbow preset's 6
      K_dtheta: 0.005              # s/rad
      K_F: 2.0e-5                  # 1/N

sources:
  command:                         # the command the ILC rewrites between trials
    file: demo/command.csv
    time_column: t
    rate: 120
    ports: {theta_c: theta_c}
  reference:                       # the desired motion (not connected: the ILC reads it)
    file: demo/command.csv
    time_column: t
    rate: 120
    ports: {theta_d: theta_c}

connections:
  - command.theta_c -> valve.theta_c
  - joint.theta -> valve.theta
  - joint.force -> valve.force
  - valve.valve_cmd -> joint.valve_cmd

record:
  command_rate:
    rate: 120
    signals: [joint.theta, command.theta_c, reference.theta_d]
  fast:
    rate: 1000
    signals: [joint.theta_true, valve.valve_cmd, joint.p_a, joint.p_b]

campaign:
  max_trials: 8
  stop: error-increased
  blocks:
    - block: p_type_ilc
      settings:
        command: command.theta_c
        reference: reference.theta_d
        measured: joint.theta
        gamma: 0.5
        cutoff_hz: 5.0
        order: 2
        lower: 0.0                 # rad, the elbow's range
        upper: 2.2
