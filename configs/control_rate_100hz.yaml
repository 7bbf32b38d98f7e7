# yaml-language-server: $schema=../results/scenario.schema.json
# Control rate 100hz: control period 10 ms instead of paper_nominal's 1 ms
# (the plant still integrates at 0.1 ms; u is held over each period). The
# MPC keeps its default horizon of 20 steps, so its preview in seconds
# scales with the period.
# Measured (4 s): no separation for anyone; max |e_x| paper 5.1e-5 m, mpc 5.8e-7 m; steady max |e_I| paper-desired 9.1e-3 N, paper-actual 1.1e-3 N, mpc 2.9e-4 N (ten times the 1 kHz values: the feedforward secant errs in O(dt)).
name: control_rate_100hz
description: >
  paper_nominal sampled at 100hz (period 10 ms). Shows how the tracking
  and grip errors scale with the control period. The two rates are the ends of the
  range studied (100 Hz to 2 kHz); every other number is paper_nominal's (choices there).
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
  timestep: 1.0e-2                 # s (100hz)
sensors: {position_noise: 0.0, velocity_noise: 0.0}
controllers:
  # poles: choice, as in paper_nominal.yaml
  paper-desired: {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual:  {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  mpc: {type: mpc}
