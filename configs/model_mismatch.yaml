# yaml-language-server: $schema=../results/scenario.schema.json
# Model mismatch: the object is 50 % heavier (1.5 kg) than the 1.0 kg all
# three controllers believe (model.params.mo). Everything else is
# paper_nominal.yaml, except F_I_d: at 5 N the desired planner's grip sags to
# about 1.6 N but holds, so F_I_d is lowered to 3 N (choice) to show where the
# bound of section 3.3, |e_I| <= ... + |dm| |x_o''|, turns into separation.
# Measured (4 s): paper-desired separates for 1.30 s (2 impacts);
# paper-actual and mpc stay in contact with a steady grip error of 1.67 N;
# mpc-robust (told the mass may be off by +-0.5 kg) holds the grip to 0.09 N
# at the price of a 3.3 N larger peak squeeze.
name: model_mismatch
description: >
  Object mass +50 % (plant mo = 1.5 kg) unknown to the controllers (they
  believe 1.0 kg), sine tracking as in paper_nominal at F_I_d = 3 N. The
  desired planner under-estimates the pushing palm's force by dm |a| and the
  holding palm lets go; the actual planner and the MPC keep contact.
  Choices: +50 % (inside the studied range -50 %..+100 %), F_I_d = 3 N.
duration: 4.0                      # s, two periods (paper_nominal)
seed: 0
plant:
  type: rigid
  timestep: 1.0e-4                 # s (paper_nominal)
  params: {m1: 1.0, m2: 1.0, mo: 1.5, b1: 1.0, b2: 1.0, c1: 1.0, c2: 1.0}   # mo: +50 % (choice)
model:
  params: {mo: 1.0}                # what the controllers believe: paper_nominal's mass
task:
  trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}   # paper_nominal
  interaction_force: 3.0           # N (choice: 5 N holds for every controller)
initial: {position_error: 0.0, velocity_error: 0.0}   # paper_nominal: none
control:
  timestep: 1.0e-3                 # s, 1 kHz (paper_nominal)
sensors: {position_noise: 0.0, velocity_noise: 0.0}
controllers:
  # poles: choice, as in paper_nominal.yaml
  paper-desired: {type: paper, planner: desired, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual:  {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  mpc: {type: mpc}
  # told that the mass may be off by up to +-0.5 kg (choice: the true error)
  mpc-robust: {type: mpc, constraints: {mass_uncertainty: 0.5}}
