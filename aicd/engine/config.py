"""Engine configuration (the real-time core). Every limit uses 0 = off where it can be off."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field, model_validator


class RealtimeConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    sched_fifo_priority: int = Field(80, ge=1, le=99, description="SCHED_FIFO priority")
    cpu: int | None = Field(1, ge=0, description="CPU to pin the engine to; null = no pinning")
    lock_memory: bool = Field(True, description="mlockall(MCL_CURRENT|MCL_FUTURE)")
    spin_us: float = Field(60.0, ge=0, le=1000, description="spin this long before a deadline")
    dma_latency_zero: bool = Field(True, description="hold /dev/cpu_dma_latency at 0")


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

    @model_validator(mode="after")
    def _limits_ordered(self) -> EngineConfig:
        if self.soft_limit_min_counts >= self.soft_limit_max_counts:
            raise ValueError("soft_limit_min_counts must be below soft_limit_max_counts")
        return self
