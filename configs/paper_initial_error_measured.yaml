# yaml-language-server: $schema=../results/scenario.schema.json
# Paper, section 4, Fig. 5 (right): "replace the desired motion trajectory with
# the actual one in the force control planner ... this has a negative effect of
# degenerating the force control performance at the steady state".  Which
# "actual motion" the paper means it does not say; both readings are run here
# (docs/paper_fidelity.md):
#   acceleration: model     z3, the acceleration the in-contact model implies
#                           for the state and the controller's own tau (exact
#                           when the model is; the project's default reading)
#   acceleration: measured  what a robot gets from its velocity sensor: the
#                           backward difference (v[k] - v[k-1]) / dt over one
#                           control period (the mean acceleration over that
#                           period: it lags z3 by about half a period)
# Everything else is paper_initial_error.yaml unchanged: the 0.1 m / 0.5 m/s
# start, the poles and the 1 kHz rate are our choices, as there.
# Measured (rigid plant): steady max |e_I| 0.00099 N (desired), 0.00011 N
# (actual, model), 0.0158 N (actual, measured: 16x desired's, the paper's
# finding); neither 'actual' run asks for a pull (desired: 13.8 N, and palm 2
# separates for 0.34 s).
name: paper_initial_error_measured
description: >
  Paper Fig. 5/6 start (0.1 m behind, 0.5 m/s slower; choice) with the 'actual'
  planner read two ways: the model state's acceleration z3 (our default) and a
  measured acceleration, the backward difference of the sensed velocity over
  one control period. With the measured one the steady-state F_I error is
  about 16x the 'desired' planner's (the paper's finding) and no pull is asked.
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
  paper-desired:         {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual:          {type: paper, planner: actual, acceleration: model, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual-measured: {type: paper, planner: actual, acceleration: measured, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
