# ECP Model 220, chapter-4 (lighter) brake setting. SI units; load-side values in the load
# frame, motor-side values in the motor frame (pulleys rm, rw: n = rw/rm = 4).
# Fitted by `aicbench fit --preset ecp220-light --shared ecp220 --maxfev 250` (stage light,
# seed 1; no hand-edited values), from the previous fit, with the amplifier's hold after
# the cut shared from ecp220: motor, amplifier, converters, encoders, belt, jw and
# integrator copied from ecp220; brake and motor brush-friction level fitted (loss 0.0030
# at reduced resolution after 203 evaluations). See docs/plant.md.
name: ecp220-light
description: ECP 220 with the chapter-4 (lighter) brake, fitted to the training table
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
  tc_nm: 6.1969e-05
  ts_nm: 9.49377e-05
  ws_rad_per_s: 0.5
  sigma0_nm_per_rad: 100.0
  sigma1_nm_s_per_rad: 0.06
  sigma2_nm_s_per_rad: 2.0e-05
  negative_scale: 1.0
load_friction:
  tc_nm: 0.000348122
  ts_nm: 0.000348585
  ws_rad_per_s: 6.08623
  sigma0_nm_per_rad: 3000.0
  sigma1_nm_s_per_rad: 1.5
  sigma2_nm_s_per_rad: 0.0025301
  negative_scale: 2.67176
  a1: 0.31
  phi1_rad: 1.59
  a2: -0.17
  phi2_rad: 0.0
  texture_std: 0.02
  texture_bins: 64
  noise_std: 0.02
  noise_tau_s: 0.005
integrator:
  max_step_s: 1.0e-05
