# Gantry-Tau, seed 001 (Wallen et al.), case 1: ILC on the motor-angle errors.
# The planar pymunk mechanism (plants/gantry_tau, 1 kHz) under two IRC5-style
# cascade P/PI axis controllers (CascadePPI FMUs, 250 Hz = Ts 4 ms); the
# 100 mm/s square of section 3.1 with lead-in / learning part / lead-out.
# Stage 1 measures the robot (sections 3-4: nominal runs, repeatability,
# motor ARX models, black-box models); stage 2 learns 10 iterations.
#   cosim run scenarios/gantry_case1.yaml --out runs/gantry_case1
name: gantry_case1
description: Gantry-Tau ILC case 1 (motor-angle errors), seed 001 section 8.1
seed: 1
duration_s: 3.24                   # the square path (810 samples at 250 Hz)

units:
  gantry:
    python: plants.gantry_tau.unit:GantryTauUnit
    rate: 1000
    inputs: {f_ext_x: 0.0, f_ext_y: 0.0}     # no external force (impulse tests only)
  axis1:
    builtin: CascadePPI
    rate: 250
    parameters:
      ref_delay: 1                 # one sample of reference communication delay: with the
                                   # cascade's own lag the motor ARX models get nk = 5, eq. (3)
  axis2:
    builtin: CascadePPI
    rate: 250
    parameters: {ref_delay: 1}

sources:
  command:                         # motor references incl. the ILC signal (rad, rad/s);
    rate: 250                      # no file: the properties stage supplies the nominal table
    ports: {q_ref1: q_ref1, q_ref2: q_ref2, qd_ff1: qd_ff1, qd_ff2: qd_ff2}

connections:
  - command.q_ref1 -> axis1.q_ref
  - command.qd_ff1 -> axis1.qd_ff
  - command.q_ref2 -> axis2.q_ref
  - command.qd_ff2 -> axis2.qd_ff
  - gantry.q1 -> axis1.q
  - gantry.qd1 -> axis1.qd
  - gantry.q2 -> axis2.q
  - gantry.qd2 -> axis2.qd
  - axis1.torque -> gantry.tau1
  - axis2.torque -> gantry.tau2

record:
  ilc:                             # what the IRC5 extension sees, every 4 ms
    rate: 250
    signals: [gantry.q1, gantry.q2, gantry.gauge_x, gantry.gauge_y, gantry.acc_x,
              gantry.acc_y, gantry.x_tool, gantry.y_tool, axis1.torque, axis2.torque]
  fast:
    rate: 1000
    signals: [gantry.constraint_error]

stages:
  - name: properties
    kind: gantry_properties
    overrides: {duration_s: 10}    # long enough for the 10 mm/s run, steps and PRBS
  - name: case1
    kind: campaign
    tables_from: [properties]      # iteration 0 = the nominal command
    overrides:
      campaign:
        max_trials: 11             # nominal + 10 iterations
        stop: max-trials
        blocks:
          - block: gantry_ilc
            settings:
              case: "1"
              models_from: properties
              gamma: 0.9
              delta: 5
              tukey_r: 100
              tukey_alpha: 0.95
              q_cutoff_hz: 10.0    # second-order Butterworth, section 8.1
              q_order: 2
report: {figures: [gantry_case]}   # cosim report RUN/case1: Fig. 12-16 analogues
