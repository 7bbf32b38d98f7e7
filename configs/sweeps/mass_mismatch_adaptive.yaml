# The adaptive MPC's goal grid: true object mass 0.25-4x the believed 1 kg
# (log-spaced, 7 values) x initial position error -0.3..+0.3 m (5 values),
# the controllers of ../mass_error_adaptive.yaml. Goal (issue 11): the
# adaptive MPC keeps contact in every run, its median peak squeeze is at most
# 1.25x paper-actual's, and its RMS position error after 2 s is <= 1e-4 m at
# every mass. The small sensor noise of mass_mismatch.yaml makes the seeds
# differ; one seed is enough for the goal's numbers.
#
# Regenerate: mpc-push sweep configs/sweeps/mass_mismatch_adaptive.yaml --out results/sweeps --force
name: mass_mismatch_adaptive
description: >
  True object mass 0.25-4 kg (model believes 1 kg) x initial position error
  -0.3..0.3 m: paper controllers, the nominal, robust and paper-matched MPCs
  and the adaptive MPC (identified mass, robust rows narrowing with the
  identification, offset-free, least squeeze, paper-matched bandwidth).
base: ../mass_error_adaptive.yaml
controllers: [paper-desired, paper-actual, paper-actual-est, mpc, mpc-robust, mpc-matched, mpc-adaptive]
repetitions: 3                      # seeds 0, 1, 2 (sensor noise)
overrides:
  - sensors.position_noise=1.0e-4   # m (mass_mismatch.yaml)
  - sensors.velocity_noise=1.0e-3   # m/s
axes:
  - key: plant.params.mo            # true object mass [kg]
    values: [0.25, 0.397, 0.63, 1.0, 1.587, 2.52, 4.0]   # 0.25 * 2^(2k/3), k = 0..6
  - key: initial.position_error     # [m]; negative = behind the reference
    values: [-0.3, -0.15, 0.0, 0.15, 0.3]
