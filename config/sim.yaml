# The simulated default: the ECP 220 plant (chapter-5 brake) in real time, AIC.
# Works out of the box: `aicd run --config config/sim.yaml`, `aicd demo`.
driver:
  name: sim
  params:
    preset: ecp220
    seed: 1
    clock: realtime

engine:
  sample_rate_hz: 10000
  settle_samples: 200
  settle_timeout_s: 2.0
  max_pulse_us: 2000000
  # supervisor heartbeat watchdog: on the shared 2-vCPU CI guests the heartbeat helper
  # was seen stalled 502-954 ms under a loaded test run (500 ms tripped by itself), so the
  # simulated default allows 1 s; on a PREEMPT_RT lab PC 100 ms is comfortable.
  watchdog_ms: 1000
  # the largest effort a HoldingLaw (aic-mixed) may hold between pulses, a fraction of full
  # scale (0 = holding off): ecp220-spring's return spring needs about 0.73 at ±8000 counts
  hold_max: 0.8
  realtime:
    sched_fifo_priority: 80
    cpu: 1
    lock_memory: true

controller:
  method: aic
  # the source's protocol allows 20-200 pulses per reference; a map fresh from the cold
  # start's training can need more than 50 at tolerance 0 on the refitted ECP 220
  n_max: 200
  aic:
    # extend the cold start's training until every map point is bracketed by what moved:
    # on this brake the source's +-100 and +-1000 us pulses move nothing. Virtual time,
    # seeds 1-4 (docs/plant.md, "Extended training"): the first `move 2000 --tol 0` met in
    # 7-9 pulses (0.40-0.45 s) instead of 21-60 (0.78-1.66 s), for 12-16 more training
    # pulses (0.5-0.8 s more at the start)
    training: extended

daemon:
  socket_path: /run/aicd/aicd.sock
  state_dir: /var/lib/aicd
  # the simulated demo trains its AIC map at the first start (the hardware configs do not:
  # there, `aicctl map train` when the axis is ready)
  train_on_cold_start: true
