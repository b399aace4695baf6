# The CANopen path without a drive: the real can-servo driver (CiA 402 over canopen +
# python-can) against the simulated CiA 402 drive (drivers/can_servo/sim_drive.py) on
# python-can's in-process `virtual` bus, the drive running the simulated ECP 220 plant.
#   aicd check --config config/can-servo-simulated.yaml
#   aicd probe --config config/can-servo-simulated.yaml
# Timeouts are far more generous than on a real bus: here the simulated drive is Python
# threads inside the engine process, sharing its GIL with the 10 kHz loop (heartbeats and
# TPDOs can be late by hundreds of ms on a loaded machine). See docs/hardware.md.
driver:
  name: can-servo
  params:
    interface: virtual
    channel: aicd-sim
    node_id: 1
    host_node_id: 127
    mode: auto                   # CST (10) if 0x6502 has it, else profile torque (4)
    sync_period_us: 1000
    host_heartbeat_ms: 20
    drive_consumer_timeout_ms: 1000
    drive_heartbeat_ms: 20
    drive_heartbeat_timeout_ms: 2000
    tpdo_timeout_ms: 2000
    abort_connection_option: 3   # 0x6007: quick stop when the host's heartbeat stops
    quick_stop_option: 2
    effort_full_scale_permille: 1000
    counts_per_position_unit: 1.0
    sdo_timeout_s: 5.0           # the drive's SDO server shares the GIL with the plant
    boot_timeout_ms: 10000       # its boot-up frame too (2 s was missed at load average 8)
    state_timeout_ms: 10000      # and its state changes (2 s walks timed out at load 13)
    simulated_drive:
      supports_cst: true
      full_scale_permille: 1000  # effort 1 = 1000 per-mille = +Vsat in the plant
      plant:
        plant: ecp220
        preset: ecp220
        seed: 1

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
