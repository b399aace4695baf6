"""A driver plug-in for the reset tests, found through a real ``aicd.drivers`` entry point.

``Bench`` stands for the hardware: it records every change of the output with the driver's
state at that moment, and fails a hook on purpose while that hook's stage is in ``fail``
(so a test can make configure fail, then succeed, as a device that comes back would).
"""

from __future__ import annotations

from typing import ClassVar

from drivers.base import Driver, DriverParams, DriverState, Reading, TimeSource

STAGES = ("configure", "activate", "read", "write", "deactivate", "close")


class Bench:
    def __init__(self) -> None:
        self.fail: set[str] = set()
        self.open = False
        self.opened = 0
        self.enabled = False
        self.effort = 0.0
        #: (effort, driver state when it was set) for every non-zero output
        self.driven: list[tuple[float, DriverState]] = []

    def check(self, stage: str) -> None:
        if stage in self.fail:
            raise OSError(f"{stage} failed on purpose")


BENCHES: dict[str, Bench] = {}


class BenchParams(DriverParams):
    bench: str = "default"


class BenchDriver(Driver[BenchParams]):
    name: ClassVar[str] = "bench"
    params_model: ClassVar[type[DriverParams]] = BenchParams
    bench: Bench | None = None  # a class default: _zero_output runs on half-built objects

    def __init__(self, params: object, clock: TimeSource) -> None:
        super().__init__(BenchParams.model_validate(params), clock)
        self.bench = BENCHES.setdefault(self.params.bench, Bench())

    @property
    def _bench(self) -> Bench:
        assert self.bench is not None
        return self.bench

    def _on_configure(self) -> None:
        if self._bench.open:
            raise OSError("configure: the device is still open (a reset must release it)")
        self._bench.open = True
        self._bench.opened += 1
        self._bench.check("configure")

    def _on_activate(self) -> None:
        self._bench.enabled = True
        self._bench.check("activate")

    def _on_deactivate(self) -> None:
        self._bench.check("deactivate")
        self._bench.enabled = False

    def _on_close(self) -> None:
        self._bench.enabled = False
        self._bench.open = False
        self._bench.check("close")

    def _zero_output(self) -> None:
        if self.bench is not None:
            self.bench.effort = 0.0

    def _read(self) -> Reading:
        self._bench.check("read")
        return Reading(0, 0, float("nan"))

    def _write(self, effort: float) -> None:
        self._bench.check("write")
        self._bench.effort = effort
        if effort != 0.0:
            self._bench.driven.append((effort, self.state))
