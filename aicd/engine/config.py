"""Engine configuration (the real-time core). Every limit uses 0 = off where it can be off.

Units are in the names: ``_hz``, ``_s``, ``_ms``, ``_us``, ``_counts``. See
``docs/engine.md`` for what each limit does inside the sample loop.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class RealtimeConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    sched_fifo_priority: int = Field(80, ge=1, le=99, description="SCHED_FIFO priority")
    cpu: int | None = Field(1, ge=0, description="CPU to pin the engine to; null = no pinning")
    lock_memory: bool = Field(True, description="mlockall(MCL_CURRENT|MCL_FUTURE)")
    spin_us: float = Field(60.0, ge=0, le=1000, description="spin this long before a deadline")
    dma_latency_zero: bool = Field(True, description="hold /dev/cpu_dma_latency at 0")
    edge_guard_us: float = Field(
        30.0,
        ge=0,
        le=90,
        description="a pulse end this close after a sample is written before that "
        "sample's read, which then follows at once (real time only; virtual time uses 0)",
    )
    gc_freeze: bool = Field(True, description="gc.freeze() + gc.disable() while the loop runs")
    edge_phase_max_delay_samples: int = Field(
        10,
        ge=0,
        le=100,
        description="a pulse may start up to this many samples late so that its end falls "
        "where the host's phase-locked interference is least (aicd/engine/edge_phase.py); "
        "real time only; 0 = off",
    )
    edge_phase_calibrate_ms: float = Field(
        800.0,
        ge=0,
        le=5000,
        description="spend this long at start-up timing edges to map the interference; "
        "0 = learn from pulse ends only",
    )
    edge_phase_period_us: float = Field(
        4000.0, gt=0, le=100_000, description="the interference's period (4 ms: HZ 250)"
    )
    edge_phase_bin_us: float = Field(50.0, gt=0, le=10_000, description="phase resolution")

    @property
    def edge_phase_period_ns(self) -> int:
        return round(self.edge_phase_period_us * 1000)

    @property
    def edge_phase_bin_ns(self) -> int:
        return round(self.edge_phase_bin_us * 1000)

    @model_validator(mode="after")
    def _phase_bins_fit(self) -> RealtimeConfig:
        bin_ns = self.edge_phase_bin_ns
        if bin_ns <= 0 or self.edge_phase_period_ns % bin_ns:
            raise ValueError(
                f"edge_phase_period_us {self.edge_phase_period_us} must be a whole multiple "
                f"of edge_phase_bin_us {self.edge_phase_bin_us}"
            )
        return self


class EngineConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    sample_rate_hz: int = Field(10_000, ge=1_000, le=20_000)
    realtime: RealtimeConfig = Field(default_factory=RealtimeConfig)
    settle_samples: int = Field(200, ge=2, le=100_000, description="identical samples = settled")
    settle_timeout_s: float = Field(2.0, gt=0, le=60)
    max_pulse_us: float = Field(2_000_000.0, gt=0, le=10_000_000, description="hard pulse cap")
    soft_limit_min_counts: int = Field(-8_000_000, ge=-(2**23))
    soft_limit_max_counts: int = Field(8_000_000, le=2**23 - 1)
    watchdog_ms: float = Field(100.0, ge=0, le=10_000, description="supervisor heartbeat; 0 = off")
    runaway_counts: int = Field(50, ge=0, description="motion with no command; 0 = off")
    late_pulse_bound_us: float = Field(20.0, ge=0, description="pulse end later than this: 'late'")
    max_jump_counts: int = Field(
        4000, ge=0, description="load-count change in one sample that is impossible; 0 = off"
    )
    pulse_lead_samples: int = Field(
        2,
        ge=1,
        le=100,
        description="a decided pulse starts this many samples after the deciding sample",
    )
    pid_max_s: float = Field(2.0, gt=0, le=600, description="PID runs this long per reference")
    sample_ring_samples: int = Field(
        1 << 17, ge=1024, le=1 << 24, description="sample ring capacity (power of two)"
    )
    command_ring_bytes: int = Field(1 << 20, ge=4096, le=1 << 28, description="power of two")
    event_ring_bytes: int = Field(1 << 22, ge=4096, le=1 << 28, description="power of two")
    map_publish_interval_s: float = Field(
        1.0, ge=0, le=60, description="least wall time between map publications; 0 = every update"
    )
    training_margin_counts: int = Field(
        200,
        ge=0,
        description="a training pulse's predicted end must stay this far inside the soft "
        "limits (aicd.control.training_plan); 0 = up to the limits",
    )
    training_b_bound: float = Field(
        1e-5,
        ge=0,
        description="the most a pulse from rest moves per µs² [counts/µs²], to bound a "
        "training pulse before any has moved; 0 = no bound",
    )
    training_coast_ratio: float = Field(
        2.0,
        ge=0,
        description="a training pulse is cut once the load has covered 1/(1 + this) of "
        "its room to the soft limit (the rest is for the coast after the cut)",
    )
    hold_max: float = Field(
        0.0,
        ge=0,
        le=1,
        description="the most effort [fraction of full scale] a HoldingLaw may hold between "
        "its pulses; a law's hold is clamped to +/- this; 0 = holding off (a law's hold is "
        "ignored, and the status says so)",
    )
    recovery_slack_counts: int = Field(
        50,
        ge=0,
        description="outside the soft limits, a recovery move may go this much further out "
        "before it trips (coast, encoder noise); 0 = not at all",
    )

    @model_validator(mode="after")
    def _limits_ordered(self) -> EngineConfig:
        if self.soft_limit_min_counts >= self.soft_limit_max_counts:
            raise ValueError("soft_limit_min_counts must be below soft_limit_max_counts")
        for name in ("sample_ring_samples", "command_ring_bytes", "event_ring_bytes"):
            v = getattr(self, name)
            if v & (v - 1):
                raise ValueError(f"{name} must be a power of two, got {v}")
        if 1_000_000_000 % self.sample_rate_hz:
            raise ValueError(
                f"sample_rate_hz must divide 1e9 ns exactly (got {self.sample_rate_hz})"
            )
        return self
