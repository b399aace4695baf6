# Real hardware: the ECP 220 on a PC7166 encoder card and a CIO-DAS08/JR-AO (ISA, port I/O).
# Needs CAP_SYS_RAWIO (root, or AmbientCapabilities=CAP_SYS_RAWIO in the unit) and /dev/port
# (CONFIG_DEVPORT). Check first: `aicd probe --config config/ecp220-isa.yaml`.
# Items marked UNCONFIRMED were not settled by any manual; see docs/hardware.md.
driver:
  name: ecp220-isa
  params:
    portio:
      backend: dev_port        # or ioperm (x86, needs `pip install portio`)
      dev_port_path: /dev/port
      check_ioports: true      # refuse ranges a kernel driver owns (/proc/ioports)
    encoder:
      base: 0x300              # UNCONFIRMED: set to the card's jumpers
      layout: hal_tiro         # UNCONFIRMED: hal_tiro | hal_stg | explicit (+ ports:)
      load_channel: 0
      motor_channel: 1
      load_invert: false
      motor_invert: false
      quadrature: 4
      icr: 0x48                # enable A/B inputs
      occr: 0x80               # binary, wrap-around
      self_check: true
      max_counts_per_sample: 4000
      sample_period_us: 100
    daq:
      base: 0x310              # set to the card's jumpers
      dac_channel: 0
      dac_justification: right # UNCONFIRMED: right (comedi) | left (1998 das08jr driver)
      dac_update: individual   # UNCONFIRMED jumper: individual | simultaneous
      zero_code: 2048
      amp_gain_v_per_v: -5.08
      amp_clamp_v: 10.0
      adc_channel: 0
      adc_range_v: 5.0         # UNCONFIRMED for the 12-bit JR-AO
      current_sense_ohms: 0.245
      current_sign: 1          # UNCONFIRMED sense polarity
      read_current: true
      eoc_timeout_us: 100

engine:
  sample_rate_hz: 10000
  settle_samples: 200
  settle_timeout_s: 2.0
  max_pulse_us: 2000000
  watchdog_ms: 100
  realtime:
    sched_fifo_priority: 80
    cpu: 1
    lock_memory: true

controller:
  method: aic
  n_max: 200  # the source's upper bound on pulses per reference (as config/sim.yaml)

daemon:
  socket_path: /run/aicd/aicd.sock
  state_dir: /var/lib/aicd
  # real hardware: no training pulses at start-up until someone has watched the axis move
  # (aicctl train runs them on request)
  train_on_cold_start: false
