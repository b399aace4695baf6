# ECP Model 220, chapter-5 brake, with a return spring on the load wheel: the `ecp220`
# preset's every fitted value unchanged (copied from ecp220.yaml, which says how they were
# fitted) plus `load_spring`. Not a rig of the source: a steady load for laws that hold an
# effort between pulses (issue 14). See docs/plant.md, "Return spring".
name: ecp220-spring
description: the ecp220 rig with a return spring on the load wheel (a steady load, issue 14)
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
load_spring:
  # 0.3 N·m/rad: the spring's torque reaches the brake's weakest break-away (0.36-0.37 N·m
  # load frame, plus the brushes) 3300 counts from rest and its strongest (0.78-0.82 N·m)
  # near 7000; at the study's span (+-8000 counts) it is 0.94 N·m, which the motor holds
  # at about 73 % effort with no help from friction (docs/plant.md, "Return spring").
  k_nm_per_rad: 0.3
  rest_counts: 0.0
integrator:
  max_step_s: 1.0e-05
