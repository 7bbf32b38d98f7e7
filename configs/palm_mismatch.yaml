# The palms are not what the robot believes: the truth plant's palm damping
# and stiffness are 0.4-2.8x the model's, unevenly between the palms (choices),
# the object weighs 2 kg against a believed 1 kg, with sensor noise and a
# 5 ms measurement delay. A robot without force sensors can identify the
# palms' total damping and stiffness from its positions, velocities and own
# commands, but not how they split between the palms (docs/estimation.md,
# "What the sensors identify"). The controllers marked -palms identify the
# palms too (estimator.identification.palms: true); the adaptive MPC's robust
# rows then carry the split it cannot identify (adaptive.split_stds).
name: palm_mismatch
description: >
  Palm damping and stiffness 0.4-2.8x the believed (b1 = 2.6, b2 = 0.5,
  c1 = 0.4, c2 = 2.8 against 1, 1, 1, 1), object mass 2 kg against a believed
  1 kg, 1 mm / 1 cm/s sensor noise and a 5 ms delay, started 0.3 m behind the
  paper's sine (choices): the estimating controllers that take the palms as
  known lose contact; identifying the palms too, the adaptive MPC keeps it.
duration: 4.0
seed: 0
plant:
  type: rigid
  timestep: 1.0e-4                 # s (paper_nominal)
  params: {m1: 1.0, m2: 1.0, mo: 2.0, b1: 2.6, b2: 0.5, c1: 0.4, c2: 2.8}   # choices
model:
  params: {m1: 1.0, m2: 1.0, mo: 1.0, b1: 1.0, b2: 1.0, c1: 1.0, c2: 1.0}   # what the controllers believe
task:
  trajectory: {type: sine, amplitude: 1.0, frequency: 0.5}   # paper_nominal
  interaction_force: 5.0           # N, paper
initial: {position_error: -0.3, velocity_error: 0.0}   # m, m/s (mass_error_adaptive)
control:
  timestep: 1.0e-3                 # s, 1 kHz
sensors: {position_noise: 1.0e-3, velocity_noise: 1.0e-2, delay_steps: 5}   # m, m/s, periods
controllers:
  paper-actual: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-actual-est: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true, estimator: {}}
  paper-actual-est-palms:
    type: paper
    planner: actual
    motion_poles: [-20, -20, -20]
    force_pole: -50
    feedforward: true
    estimator: {identification: {palms: true}}
  # the adaptive MPC of mass_error_adaptive.yaml, palms taken as the model's
  mpc-adaptive:
    type: mpc
    weights: {position: 1.0e6, velocity: 7.5e3, acceleration: 18.75, force: 1.0, input: [1.5625e-2, 4.0e-4]}
    adaptive:
      mass: true
      mass_update_fraction: 0.005
      mass_update_stds: 1.0
      robust: true
      robust_stds: 2.0             # the ends at m_hat -+ 2 mo_std (a 95 % interval, docs/estimation.md)
      robust_grip: 0.5
      disturbance: filter
      force_objective: least_squeeze
    solver: {max_iter: 1000}
    estimator: {identification: {mass_prior_std: 1.0, bandwidth: 70.0}}
  # the same, identifying the palms' totals and carrying their split in the robust rows
  mpc-adaptive-palms:
    type: mpc
    weights: {position: 1.0e6, velocity: 7.5e3, acceleration: 18.75, force: 1.0, input: [1.5625e-2, 4.0e-4]}
    adaptive:
      mass: true
      mass_update_fraction: 0.005
      mass_update_stds: 1.0
      robust: true
      robust_stds: 2.0             # the ends at m_hat -+ 2 mo_std (a 95 % interval, docs/estimation.md)
      robust_grip: 0.5
      disturbance: filter
      force_objective: least_squeeze
      split_stds: 2.0
    solver: {max_iter: 1000}
    estimator: {identification: {mass_prior_std: 1.0, palms: true}}   # bandwidth 20 (the default):
      # with the palms identified the regressors H[v], H[x] carry the sensors' noise (errors in
      # variables), so a faster filter costs accuracy: measured here, the final mass 0.4 % off at
      # 20 rad/s, 2.9 % at 40, 10.9 % at 70
