# Calibration of the identification's confidence: is the reported interval
# honest when the palms' damping and stiffness are wrong as well as the mass?
# The controllers believe palms of b_i = c_i = 1 and an object of 1 kg; the
# truth plant's palms are 0.3-0.45x or 2.6-3x in each of the four palm
# parameters, its object 0.22-4.7x, with sensor noise and a measurement
# delay (those of ../palm_mismatch.yaml), without and with force sensors. The estimators identify m_o, the
# external force and the palms' total damping and stiffness
# (identification.palms: true, docs/estimation.md); the adaptive MPC carries the
# palm split it cannot identify in its robust rows (adaptive.split_stds).
# Coverage = the share of runs whose final 95 % interval, m_hat +- 1.96 mo_std,
# holds the true mass (metric est_mass_covered); the coverage table is
# results/sweeps/identification_calibration/coverage.md.
#
# 2 x 2 x 2 x 2 palms x 4 masses x 2 sensor sets = 128 points x 2 controllers = 256 runs.
# Regenerate: mpc-push sweep configs/sweeps/identification_calibration.yaml --out results/sweeps
#   then:     python -m mpc_push.experiments.coverage results/sweeps/identification_calibration
name: identification_calibration
description: >
  Each palm's damping and stiffness at 0.3-0.45x or 2.6-3x (a two-level
  factorial) x object mass 0.22-4.7 kg x without and with force sensors
  (0.2 N), against a model of b_i = c_i = 1, m_o = 1 kg, with sensor noise
  (1 mm, 1 cm/s) and a 5 ms measurement delay, on the paper's sine task from
  0.3 m behind: does the identified mass's 95 % interval hold the truth, and
  does the adaptive MPC keep contact or say its model is wrong?
base: ../palm_mismatch.yaml
controllers: [paper-actual-est-palms, mpc-adaptive-palms]
axes:
  # each palm's damping and stiffness at two levels near the ends of 0.3-3x
  # (a two-level factorial, other values per palm so no two palms match),
  # and 4 masses over 0.2-5x, with and without force sensors
  - key: plant.params.b1
    values: [0.35, 2.8]
  - key: plant.params.b2
    values: [0.45, 2.9]
  - key: plant.params.c1
    values: [0.3, 2.6]
  - key: plant.params.c2
    values: [0.4, 3.0]
  - key: plant.params.mo             # [kg]; about log-spaced over 0.2-5x the believed 1 kg
    values: [0.22, 0.7, 2.0, 4.7]
  - key: sensors.force_noise        # [N]; null = no force sensors
    values: [null, 0.2]
success:
  - separation_time <= 0
metrics:
  - est_mass_covered
  - est_mass_z_final
  - est_mass_error_final
  - separation_time
  - est_alarms
  - est_alarm_before_separation
  - peak_squeeze
