# yaml-language-server: $schema=../results/scenario.schema.json
# Paper, section 4, Figs. 3 and 4: sine tracking from rest, no initial error.
# The paper's numbers: x_d(t) = sin(w t) (amplitude 1), F_I_d = 5 N, initial
# F1 = F2 = 0. The paper gives no masses, gains, frequency or sample rate;
# those below are OUR documented choices (marked "choice").
name: paper_nominal
description: >
  Paper Fig. 3/4: x_d = sin(2 pi 0.5 t), F_I_d = 5 N, palms touching with zero
  force at t = 0. Expect no separation, palms swapping roles twice per period,
  F_I converging first-order to 5 N, small tracking errors.
duration: 4.0                      # s, two periods (choice)
seed: 0
plant:
  type: rigid
  timestep: 1.0e-4                 # s (choice)
  params: {m1: 1.0, m2: 1.0, mo: 1.0, b1: 1.0, b2: 1.0, c1: 1.0, c2: 1.0}   # choice
task:
  trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}   # amplitude: paper; 0.5 Hz: choice
  interaction_force: 5.0           # N, paper (the text says N-m: a typo)
initial:
  position_error: 0.0              # paper: none
  velocity_error: 0.0
control:
  timestep: 1.0e-3                 # s, 1 kHz (choice)
sensors: {position_noise: 0.0, velocity_noise: 0.0}
controllers:
  # poles: choice (the paper only says "placing the poles at any desired locations")
  # feedforward: true (dF1_d/dt in the force loop) is our addition: the paper's
  # force loop is v2 = k_f (F1_d - F1) (paper_exact.yaml). planner: actual reads
  # "the actual motion" as the model state's acceleration z3 (acceleration:
  # model, the default; the measured reading: paper_initial_error_measured.yaml).
  paper-desired: {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual:  {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  # our contribution: OSQP MPC with F1 >= 0, F2 <= 0 hard (every key and default: mpc_push/controllers/mpc/settings.py)
  mpc: {type: mpc, horizon: 20}
