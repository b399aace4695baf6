# Real hardware: a CANopen CiA 402 servo drive on SocketCAN (`ip link set can0 up type can
# bitrate 1000000` first). Check with `aicd probe --config config/can-servo.yaml`.
# Vendor-dependent values (0x6007, 0x605A, position units) are marked; see docs/hardware.md.
# Objects the drive's EDS lacks are done without (aicd probe lists them), except those this
# file sets explicitly: set such a key to null if the drive has no such object.
# Keep the amplifier's enable off until `aicd probe` has configured the drive.
driver:
  name: can-servo
  params:
    interface: socketcan
    channel: can0
    node_id: 1
    host_node_id: 127
    eds: /etc/aicd/drive.eds     # the drive vendor's EDS file
    mode: auto                   # CST (10) if 0x6502 has it, else profile torque (4)
    sync_period_us: 1000
    host_loss_stop: auto         # 0x1016 heartbeat consumer, else node guarding 0x100C/0x100D
    host_heartbeat_ms: 20
    drive_consumer_timeout_ms: 100
    guard_time_ms: 20            # node guarding only: the drive stops 20 x 5 = 100 ms after
    life_time_factor: 5          #   our last guard request
    drive_heartbeat_ms: 20
    drive_heartbeat_timeout_ms: 100
    tpdo_timeout_ms: 20
    abort_connection_option: 3   # UNCONFIRMED value list: 1 fault, 2 disable voltage, 3 quick stop
    quick_stop_option: 2         # 0x605A: quick-stop ramp, then SWITCH ON DISABLED
    torque_slope_permille_per_s: null   # PT only, 0x6087; null = the largest the drive takes
    rpdo_every_sync: false       # true: RPDO type 1 repeated every SYNC (set-point deadline)
    effort_full_scale_permille: 1000   # effort 1 = rated torque 0x6076
    counts_per_position_unit: 1.0      # load counts per 0x6064 unit (drive dependent)
    position_invert: false
    boot_timeout_ms: 2000
    reset_node: true
    state_timeout_ms: 2000       # per CiA 402 state walk (ros2_canopen waits 5 s)
    mode_timeout_ms: 1000        # until 0x6061 shows the mode
    sdo_timeout_s: 0.3
    auto_fault_reset: false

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
