# The ISA hardware path without the hardware: the real ecp220-isa driver (PC7166 encoders +
# CIO-DAS08/JR-AO DAC/ADC) on the `emulated` port-I/O backend. Register-level emulators of the
# LS7166 board and the DAS08/JR-AO sit at the configured base addresses, coupled to the
# simulated ECP 220 plant (DAC -> amplifier -> plant -> quadrature A/B -> LS7166 counters).
#   aicd check --config config/ecp220-isa-emulated.yaml
#   aicd probe --config config/ecp220-isa-emulated.yaml
driver:
  name: ecp220-isa
  params:
    portio:
      backend: emulated
      io_cycle_ns: 1000        # emulated ISA I/O cycle per port access
    encoder:
      base: 0x300
      layout: hal_tiro         # UNCONFIRMED board map; the emulator follows it
      load_channel: 0
      motor_channel: 1
      quadrature: 4
      max_counts_per_sample: 4000
      sample_period_us: 100
    daq:
      base: 0x310
      dac_channel: 0
      dac_justification: right # UNCONFIRMED; the emulator follows it
      dac_update: individual
      amp_gain_v_per_v: -5.08
      amp_clamp_v: 10.0
      adc_channel: 0
      current_sense_ohms: 0.245
    emulator:
      plant:
        plant: ecp220          # drivers.sim.plant.Ecp220Plant; `simple` = a small stand-in
        preset: ecp220
        seed: 1
      adc_conversion_us: 10      # UNSOURCED; not the emulator's 50 us default: see docs/hardware.md

engine:
  sample_rate_hz: 10000
  settle_samples: 200
  settle_timeout_s: 2.0
  max_pulse_us: 2000000
  watchdog_ms: 1000           # the emulators cost CPU in the engine process; see docs/hardware.md

controller:
  method: aic
  n_max: 200  # the source's upper bound on pulses per reference (as config/sim.yaml)

daemon:
  socket_path: /run/aicd/aicd.sock
  state_dir: /var/lib/aicd
