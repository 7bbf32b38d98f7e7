# The region of attraction of each controller.  Over a grid
# of initial position error x initial velocity error (both palms touching the
# object, zero force, as in paper_initial_error), where does each controller
# keep both palms on the object, and where does it ask a palm to pull?
# Controllers: the paper's law with both planners, with and without our
# dF1_d/dt force feedforward (feedforward: false is the paper's own force
# loop, docs/paper_fidelity.md), the 'actual' planner on the measured
# acceleration, and the MPC.  The MPC has no feedforward switch: its QP
# previews F1_d over the whole horizon, which a feedforward cannot be
# separated from.
# The grid (position -0.3..0.3 m, velocity -1.5..1.5 m/s, both including 0) and
# the 2 s duration are our choices: every run here has converged or failed by
# then (the paper's motion converges in about 0.5 s).  Negative = behind /
# slower than the reference, which starts moving in +x.
#
# Success (the `success` rule below, docs/sweeps.md) = in contact and
# pull-free: no separation (separation_time <= 0) and no pull demanded
# (max_pull_demand <= 0: the controller's own model never predicts a pull
# for its command).  No tolerance: on this grid 4 runs that never separate
# ask for 0.019-0.026 N and open gaps of 0.09-0.4 um (paper-desired and -noff
# at -0.15 m, +0.75 m/s; paper-actual-noff there and at +0.075 m, -0.75 m/s)
# and count as failures; every run that separates asks for 0.22 N or more,
# so `max_pull_demand <= 0.05` (1 % of F_I_d) would count exactly the runs
# that stay in contact.
# runs.csv has both metrics per run; the report plots them per axis.
#
# Regenerate: mpc-push sweep configs/sweeps/region_of_attraction.yaml --out results/sweeps
name: region_of_attraction
description: >
  Initial position error -0.3..0.3 m x initial velocity error -1.5..1.5 m/s on
  the paper's sine task (1 m, 0.5 Hz, F_I_d = 5 N, 2 s): the paper controller
  with the 'desired' and 'actual' planners, each with and without the dF1_d/dt
  feedforward (our addition), the 'actual' planner on the measured
  acceleration, and the MPC. Success = in contact and pull-free (no
  separation, no pull demanded).
base: ../paper_initial_error_measured.yaml
controllers: [paper-desired, paper-desired-noff, paper-actual, paper-actual-noff, paper-actual-measured, mpc]
overrides:
  - duration=2.0
  - "controllers.paper-desired-noff={type: paper, planner: desired, feedforward: false}"
  - "controllers.paper-actual-noff={type: paper, planner: actual, acceleration: model, feedforward: false}"
  - "controllers.mpc={type: mpc, horizon: 20}"
axes:
  - key: initial.position_error     # [m]
    linspace: [-0.3, 0.3, 9]        # steps of 0.075
  - key: initial.velocity_error     # [m/s]
    linspace: [-1.5, 1.5, 9]        # steps of 0.375
success:
  - separation_time <= 0
  - max_pull_demand <= 0            # [N]
metrics:
  - separation_time
  - max_gap
  - max_pull_demand
  - max_abs_interaction_force_error_steady
  - position_settling_time
