# Headline study: how wrong may the object mass be, and how
# far off may the object start, before a palm separates -- and what does
# identifying the mass online change?  The controllers always believe 1 kg
# (model.params.mo of the base); the truth plant's object weighs 0.25 .. 4 kg
# (0.25-4x, log-spaced, 7 values).  The start is off by -0.3 .. +0.3 m (5
# values, steps of 0.15 m): both signs, because they differ (behind the
# reference, which starts moving in +x, the 'desired' planner asks palm 2 to
# pull; ahead, it does not); the base's initial velocity error is 0, so the
# position error is all there is. Five starts, not finer: 13 starts (steps of
# 0.05 m) would be 2.6x the runs (1911), about 9 minutes on two cores (3.5 runs/s here).
# Small sensor noise makes the three seeds differ (the bands in the plots).
#
# The controllers are those of ../mass_error_adaptive.yaml: the paper's law
# with the 'desired' and 'actual' planners, 'actual' on the estimator with the
# identified mass, the nominal MPC, the MPC robust to +-0.5 kg, the MPC with
# the paper's bandwidth, and the adaptive MPC (identified mass in the QP,
# robust rows narrowing with the identification, offset-free, least squeeze,
# paper-matched weights). The adaptive MPC's targets: contact in every run,
# median peak squeeze at most 1.25x paper-actual's, RMS position error after
# 2 s <= 1e-4 m at every mass.
#
# The steady-state metrics (``*_steady``) are taken after 2 s here
# (metrics.transient=2.0), the window of the targets above; the scenario files
# themselves use 0.5 s.
#
# 35 points x 7 controllers x 3 seeds = 735 runs.
# Regenerate: mpc-push sweep configs/sweeps/mass_mismatch.yaml --out results/sweeps
# (add --force where the folder holds a sweep of another definition, docs/sweeps.md)
name: mass_mismatch
description: >
  True object mass 0.25-4 kg (model believes 1 kg) x initial position error
  -0.3..+0.3 m x 3 noise seeds, on the paper's sine task (1 m, 0.5 Hz,
  F_I_d = 5 N, 4 s): paper controllers ('desired', 'actual', 'actual' with the
  identified mass), the nominal, robust and paper-matched MPCs and the
  adaptive MPC. Success = no separation (both palms on the object throughout).
base: ../mass_error_adaptive.yaml
controllers: [paper-desired, paper-actual, paper-actual-est, mpc, mpc-robust, mpc-matched, mpc-adaptive]
repetitions: 3                      # seeds 0, 1, 2 (sensor noise)
overrides:
  - sensors.position_noise=1.0e-4   # m
  - sensors.velocity_noise=1.0e-3   # m/s
  - metrics.transient=2.0           # s: steady metrics after 2 s (the targets' window)
axes:
  - key: plant.params.mo            # true object mass [kg]
    values: [0.25, 0.397, 0.63, 1.0, 1.587, 2.52, 4.0]   # 0.25 * 2^(2k/3), k = 0..6
  - key: initial.position_error     # [m]; negative = behind the reference
    values: [-0.3, -0.15, 0.0, 0.15, 0.3]
# The squeeze target per mass: each controller's peak squeeze over paper-actual's on the same
# point and seed, median per true mass; pairs where a run lost contact shown apart (docs/sweeps.md).
report:
  ratio: {metric: peak_squeeze, baseline: paper-actual, by: plant.params.mo}
