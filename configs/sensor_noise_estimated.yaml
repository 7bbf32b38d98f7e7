# yaml-language-server: $schema=../results/scenario.schema.json
# sensor_noise.yaml's scenario (5 mm, 5 cm/s, 1 N; seed 0), with controllers
# that act on the estimator's estimate (estimator: {}, every key at its
# default: mpc_push/estimation/settings.py; noise and delay null = the sensors
# block below, the datasheet the robot has). The raw-measurement controllers
# of sensor_noise.yaml are here too, so the report compares both on the same
# noise. The *-est paper controllers identify the object mass and use it in
# their law and planner (here it is right: 1 kg); docs/estimation.md, "In a
# controller". A separate file (not more controllers in sensor_noise.yaml):
# sensor_noise stays the study of the raw measurement.
# mpc-est-ls is the estimating MPC tuned for this noise (its target: grip
# and position error at most paper-actual's on the same noise):
# - force_objective: least_squeeze (mpc_push/controllers/mpc/adaptive.py, 4.):
#   mpc-est tracks eq. 21 on the *reference* acceleration, so its grip error is
#   m_o (a_d - a) whenever its noisy motion loop moves a off a_d (correlation
#   0.78 between e_I and m_o (a_d - a) measured on mpc-est); paper-actual
#   builds eq. 21 on its own acceleration and does not see it. Least squeeze
#   builds it on the plan's predicted acceleration: max |e_I| 0.48 -> 0.050 N.
#   The paper-matched weights alone (slower motion loop, smaller a - a_d)
#   gave 0.29 N: the reference, not the bandwidth, is the cause.
# - estimator disturbance: false: here nothing pushes on the object and the
#   model is right, and the disturbance state lets the filter explain position
#   noise as a slowly varying force that the loop then follows (estimate error
#   0.42 -> 0.39 mm rms, seed 0). With it max |e_x| was above paper-actual's
#   on seeds 1 and 2 (2.03 vs 1.95 mm, 1.66 vs 1.39 mm); without it below on
#   seeds 0, 1, 2. Keep the state (the default) wherever an external force or
#   a model error is possible: it is what makes the MPC offset-free.
# Measured (4 s, after the 0.5 s transient; results/sensor_noise_estimated/):
# max |e_I| paper-actual 0.072 N -> paper-actual-est 0.0038 N,
# paper-measured 0.61 N -> paper-measured-est 0.10 N, mpc 2.1 N -> mpc-est 0.48 N
# -> mpc-est-ls 0.041 N; max |e_x| 1.1-1.3 mm for all, mpc-est-ls 1.0 mm;
# effort int u^2 dt about 10x (paper) and 26x (mpc) smaller; nobody separates;
# no monitor alarm; the identified mass stays within 5 % from 0.34 s on.
# Seeds 1, 2 (--set seed=N): max |e_I| paper-actual 0.068 / 0.130 N, mpc-est-ls
# 0.062 / 0.058 N; max |e_x| 1.95 / 1.39 mm against 1.71 / 1.37 mm.
name: sensor_noise_estimated
description: >
  sensor_noise with controllers acting on a Kalman estimate (filter +
  mass identification + model-trust monitor, noise levels from the sensors
  block) next to the raw-measurement ones: how much of the noise the
  estimator keeps from the grip force.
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
sensors:
  position_noise: 5.0e-3           # m (sensor_noise.yaml)
  velocity_noise: 5.0e-2           # m/s (sensor_noise.yaml)
  force_noise: 1.0                 # N (sensor_noise.yaml)
controllers:
  # poles: choice, as in paper_nominal.yaml
  paper-actual:  {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true}
  paper-measured: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true, force_feedback: measured}
  mpc: {type: mpc}
  paper-actual-est: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true, estimator: {}}
  # force_feedback: measured with an estimator: z4 = the estimate of the measured F1 (filtered, the force sensors fused)
  paper-measured-est: {type: paper, planner: actual, motion_poles: [-20, -20, -20], force_pole: -50, feedforward: true, force_feedback: measured, estimator: {}}
  mpc-est: {type: mpc, estimator: {}}
  # the estimating MPC tuned for this noise (notes above)
  mpc-est-ls: {type: mpc, estimator: {disturbance: false}, adaptive: {force_objective: least_squeeze}}
