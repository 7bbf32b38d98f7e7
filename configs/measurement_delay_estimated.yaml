# yaml-language-server: $schema=../results/scenario.schema.json
# measurement_delay.yaml's scenario (30 ms delay, no noise), with controllers
# that act on the estimator's estimate (estimator: {}: delay null = the
# sensors' delay_steps, 30). The estimator carries the delay (it fuses each
# measurement at its own time and predicts to now with the commands issued
# since), so there is no delay_compensation: a scenario with both is an error
# (one mechanism, not two; docs/estimation.md, "In a controller"). The raw
# controllers of measurement_delay.yaml are here too. A separate file, so the
# committed results of measurement_delay stay as they are.
# Measured (4 s; results/measurement_delay_estimated/): raw, paper-desired
# separates for 0.14 s and mpc diverges (12.7 m); with the estimator nobody
# separates and every controller is stable, at the numbers of
# measurement_delay's *-comp controllers (paper-actual-est max |e_x| 5.6e-6 m,
# mpc-est 4.7e-7 m): without noise, on the exact model, the prediction is exact.
# With sensor_noise's noise on top (5 mm, 5 cm/s, 1 N) measured: paper-actual-est
# max |e_x| 1.7 mm, max |e_I| 0.005 N after the transient; mpc-est 1.5 mm,
# 0.59 N; no separation.
name: measurement_delay_estimated
description: >
  measurement_delay with controllers acting on a Kalman estimate that
  carries the 30 ms delay (no delay_compensation) next to the raw ones:
  the estimate restores stability and contact.
duration: 4.0
seed: 0
plant:
  type: rigid
  timestep: 1.0e-4                 # s (paper_nominal)
  params: {m1: 1.0, m2: 1.0, mo: 1.0, b1: 1.0, b2: 1.0, c1: 1.0, c2: 1.0}   # paper_nominal
task:
  trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}   # paper_nominal
  interaction_force: 5.0           # N, paper
initial: {position_error: 0.0, velocity_error: 0.0}   # paper_nominal: none
control:
  timestep: 1.0e-3                 # s, 1 kHz (paper_nominal)
sensors: {position_noise: 0.0, velocity_noise: 0.0, delay_steps: 30}   # 30 ms (measurement_delay.yaml)
controllers:
  # poles: choice, as in paper_nominal.yaml
  paper-desired: {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual:  {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  mpc: {type: mpc}
  paper-desired-est: {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true, estimator: {}}
  paper-actual-est: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true, estimator: {}}
  mpc-est: {type: mpc, estimator: {}}
