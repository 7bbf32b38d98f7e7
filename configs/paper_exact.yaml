# yaml-language-server: $schema=../results/scenario.schema.json
# The paper's controller exactly as the paper writes it, on the initial-error
# start of paper_initial_error.yaml (Figs. 5/6).  The one difference from our
# default paper controller: no force feedforward.  The paper only places the
# pole of z4' = v2 (eqs. 18-19): v2 = k_f (F1_d - F1); the dF1_d/dt term our
# controllers feed forward by default (feedforward: true) is our addition
# (docs/paper_fidelity.md).
# The planner is eq. 21 in both variants, the 'actual' one in both readings
# of "the actual motion" (model z3; measured: the backward difference of the
# sensed velocity).  Poles, rate and the 0.1 m / 0.5 m/s start are our
# choices (the paper gives none), the same as in paper_initial_error.yaml.
# Measured (rigid plant): steady max |e_I| 0.62 N for every controller here
# (12 % of F_I_d; with the feedforward 0.00099 / 0.00011 N); paper-actual
# asks for a 6.5 N pull and palm 2 separates for 0.10 s.
name: paper_exact
description: >
  The paper's controller without our dF1_d/dt force feedforward (feedforward:
  false), started 0.1 m behind and 0.5 m/s slower than the reference (choice;
  poles and rate as in paper_initial_error, choice). Without the feedforward
  the steady-state F_I error is about 0.62 N (12 %) for both planners and the
  'actual' planner also asks for a pull at the start.
duration: 4.0
seed: 0
plant:
  type: rigid
  timestep: 1.0e-4
  params: {m1: 1.0, m2: 1.0, mo: 1.0, b1: 1.0, b2: 1.0, c1: 1.0, c2: 1.0}
task:
  trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}
  interaction_force: 5.0
initial:
  position_error: -0.1             # m (choice)
  velocity_error: -0.5             # m/s (choice)
control:
  timestep: 1.0e-3
sensors: {position_noise: 0.0, velocity_noise: 0.0}
controllers:
  paper-desired:         {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: false}
  paper-actual:          {type: paper, planner: actual, acceleration: model, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: false}
  paper-actual-measured: {type: paper, planner: actual, acceleration: measured, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: false}
