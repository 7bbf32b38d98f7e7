# yaml-language-server: $schema=../results/scenario.schema.json
# Paper, section 4, Figs. 5 and 6: the same task started with large initial
# position and velocity errors. The paper gives no error sizes; ours (below)
# are a documented choice large enough that the "desired" planner asks a palm
# to pull. On our truth plant that palm separates instead (for 0.34 s here).
# Measured: at -0.2 m / -0.5 m/s the separated paper-desired loop never
# regains contact and diverges (its in-contact model no longer holds).
name: paper_initial_error
description: >
  Paper Fig. 5/6: sine tracking started 0.1 m behind and 0.5 m/s slower than
  the reference. The desired planner demands a pull (palm 2 separates on the
  rigid plant); the actual planner does not (the paper reports a cost in
  steady-state F_I accuracy for it); the motion converges in about 0.5 s.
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
  # feedforward: true (dF1_d/dt in the force loop) is our addition: the paper's
  # force loop is v2 = k_f (F1_d - F1) (paper_exact.yaml). planner: actual reads
  # "the actual motion" as the model state's acceleration z3 (acceleration:
  # model, the default; the measured reading: paper_initial_error_measured.yaml).
  paper-desired: {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual:  {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  # our contribution: OSQP MPC with F1 >= 0, F2 <= 0 hard (every key and default: mpc_push/controllers/mpc/settings.py)
  mpc: {type: mpc, horizon: 20}
