"""Driver plug-ins for tests, found through a real ``aicd.drivers`` entry point.

``FakeAxis`` stands for the hardware: it records what the driver did to it, so a test
can see whether anything was left enabled or at non-zero output. ``FailingDriver``
subclasses raise on purpose at one stage each.
"""

from __future__ import annotations

from typing import ClassVar

from pydantic import Field

from drivers.base import Driver, DriverParams, DriverState, Reading, TimeSource


class FakeAxis:
    def __init__(self) -> None:
        self.open = False
        self.enabled = False
        self.effort = 0.0
        self.position_counts = 0
        self.writes: list[float] = []


AXES: dict[str, FakeAxis] = {}


class GoodParams(DriverParams):
    axis: str = "default"
    counts_per_rev: int = Field(16000, gt=0)


class GoodDriver(Driver):
    name: ClassVar[str] = "good"
    params_model: ClassVar[type[DriverParams]] = GoodParams
    fail_stage: ClassVar[str | None] = None

    def __init__(self, params: object, clock: TimeSource) -> None:
        if self.fail_stage == "init":
            raise RuntimeError("init failed on purpose")
        super().__init__(params, clock)  # type: ignore[arg-type]
        assert isinstance(self.params, GoodParams)
        self.axis = AXES.setdefault(self.params.axis, FakeAxis())

    def _maybe_fail(self, stage: str) -> None:
        if self.fail_stage == stage:
            raise OSError(f"{stage} failed on purpose")

    def _on_configure(self) -> None:
        self.axis.open = True
        self._maybe_fail("configure")

    def _on_activate(self) -> None:
        self.axis.enabled = True
        self.axis.effort = 0.0
        self._maybe_fail("activate")

    def _on_deactivate(self) -> None:
        self._maybe_fail("deactivate")
        self.axis.enabled = False

    def _on_close(self) -> None:
        self._maybe_fail("close")
        self.axis.open = False

    def _zero_output(self) -> None:
        axis = getattr(self, "axis", None)
        if axis is not None:
            axis.effort = 0.0
            if self.state is not DriverState.ACTIVE:  # a fault: the hardware is disabled too
                axis.enabled = False

    def _read(self) -> Reading:
        self._maybe_fail("read")
        return Reading(self.axis.position_counts, self.axis.position_counts, float("nan"))

    def _write(self, effort: float) -> None:
        self._maybe_fail("write")
        self.axis.effort = effort
        self.axis.writes.append(effort)


def _failing(stage: str) -> type[GoodDriver]:
    return type(f"Fail_{stage}", (GoodDriver,), {"fail_stage": stage, "name": f"fail-{stage}"})


FailInit = _failing("init")
FailConfigure = _failing("configure")
FailActivate = _failing("activate")
FailDeactivate = _failing("deactivate")
FailClose = _failing("close")
FailRead = _failing("read")
FailWrite = _failing("write")


class NotADriver:
    pass
