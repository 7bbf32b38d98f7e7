# Headline study of issue 5: how wrong may the object mass be, and how far off
# may the object start, before a palm separates?  The controllers always
# believe 1 kg (model.params.mo); the truth plant's object weighs 0.5 .. 2 kg
# (-50 % .. +100 %).  The start is off by -0.3 .. +0.3 m: both signs, because
# they differ (behind the reference, which starts moving in +x, the
# 'desired' planner asks palm 2 to pull; ahead, it does not).  The base's
# initial velocity error is set to 0 so that the position error is all there
# is.  Small sensor noise makes the three seeds differ (the bands in the plots).
#
# Regenerate: mpc-push sweep configs/sweeps/mass_mismatch.yaml --out results/sweeps
# (no --force: runs stored by other code are recomputed, docs/sweeps.md)
name: mass_mismatch
description: >
  True object mass 0.5-2 kg (model believes 1 kg) x initial position error
  -0.3..+0.3 m, paper controllers ('desired' and 'actual' planners) vs the MPC
  (nominal, and robust to +-0.5 kg),
  on the paper's sine task (1 m, 0.5 Hz, F_I_d = 5 N, 4 s). Success = no
  separation (both palms on the object throughout).
base: ../paper_initial_error.yaml
controllers: [paper-desired, paper-actual, mpc, mpc-robust]
repetitions: 3                      # seeds 0, 1, 2 (sensor noise)
overrides:
  # the MPC told the mass may be off by +-0.5 kg (robust push-only/grip rows)
  - "controllers.mpc-robust={type: mpc, horizon: 20, constraints: {mass_uncertainty: 0.5}}"
  - model.params.mo=1.0             # believed mass, fixed
  - initial.velocity_error=0.0      # the position error alone
  - sensors.position_noise=1.0e-4   # m
  - sensors.velocity_noise=1.0e-3   # m/s
axes:
  - key: plant.params.mo            # true object mass [kg]
    linspace: [0.5, 2.0, 7]         # 0.5, 0.75, ..., 2.0
  - key: initial.position_error     # [m]; negative = behind the reference
    linspace: [-0.3, 0.3, 13]       # steps of 0.05
