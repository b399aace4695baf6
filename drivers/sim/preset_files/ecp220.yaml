# ECP Model 220, chapter-5 brake setting. SI units; load-side values in the load frame,
# motor-side values in the motor frame (pulleys rm, rw: n = rw/rm = 4).
# Fitted by `aicbench fit` (no hand-edited values), stages in order, seed 1:
#   breakaway (maxfev 80) -> open (best checkpoint after 123 evaluations) -> closed (150),
# starting from the first guess of commit 233e894; then `aicbench fit --preset ecp220
# --stages small --maxfev 30` from amplifier k0 = 5 V/A (the new parameter's first guess).
# amplifier.hold_after_cut (the drive holds 0 V once the pulse's current is cut: dynamic
# braking, as the source describes it) was switched on after that fit, with no value
# refitted: every fingerprint but the two it never met stayed in band. See docs/plant.md.
# Then (issue 13, 2026-12-24) `aicbench fit --preset ecp220 --stages hunt --maxfev 100`: the
# brake's Stribeck curve and viscous term only (load tc/ts, ws, sigma2, negative_scale), so
# that ZN PID hunts as the rig's did and never settles to tol 7; the shared keys (motor,
# amplifier, belt, inertias) did not move, so ecp220-light stays fitted. See docs/plant.md.
name: ecp220
description: ECP 220 with the chapter-5 brake, fitted to the source's fingerprints
motor:
  kt_nm_per_a: 0.061
  ke_v_s_per_rad: 0.061
  r_ohm: 1.896
  l_h: 0.00266
  jm_kgm2: 5.94453e-05
amplifier:
  gain_v_per_v: -5.08
  vsat_v: 10.0
  zero_command_current_gain_v_per_a: 5.14347
  hold_after_cut: true
converters:
  dac_bits: 12
  dac_range_v: 5.0
  adc_bits: 12
  adc_range_v: 5.0
  r_sense_ohm: 0.245
encoders:
  load_counts_per_rev: 16000
  motor_counts_per_rev: 4000
  counter_bits: 24
belt:
  rm_m: 0.01
  rw_m: 0.04
  kb_n_per_m: 31734.3
  cb_n_s_per_m: 6.0
  pretension_std: 0.05
  pretension_friction_gain: 0.5
jw_kgm2: 0.00116248
motor_friction:
  tc_nm: 0.00525303
  ts_nm: 0.00804774
  ws_rad_per_s: 0.5
  sigma0_nm_per_rad: 100.0
  sigma1_nm_s_per_rad: 0.06
  sigma2_nm_s_per_rad: 2.0e-05
  negative_scale: 1.0
load_friction:
  tc_nm: 0.376143
  ts_nm: 0.538311
  ws_rad_per_s: 0.0779346
  sigma0_nm_per_rad: 3000.0
  sigma1_nm_s_per_rad: 1.45375
  sigma2_nm_s_per_rad: 0.00651126
  negative_scale: 0.949104
  a1: 0.275594
  phi1_rad: 1.77533
  a2: -0.200687
  phi2_rad: 0.0
  texture_std: 0.02
  texture_bins: 64
  noise_std: 0.02
  noise_tau_s: 0.005
integrator:
  max_step_s: 1.0e-05
