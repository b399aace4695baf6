"""What else runs on the host during an ``aicbench axes`` window: the real-time threads of
other processes (another user's engine on the same CPU makes every variant a shared-CPU
one), and whether a window was clean of them."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any


def foreign_realtime() -> list[dict[str, Any]]:
    """Every SCHED_FIFO/SCHED_RR user thread on the machine now (``{"comm", "tid", "prio",
    "cpus"}``), so a window shows what real-time work shared its CPUs (other users' engines)."""
    found = []
    for task in Path("/proc").glob("[0-9]*/task/[0-9]*"):
        try:
            tid = int(task.name)
            if os.sched_getscheduler(tid) not in (os.SCHED_FIFO, os.SCHED_RR):
                continue
            prio = os.sched_getparam(tid).sched_priority
            cpus = sorted(os.sched_getaffinity(tid))
            comm = (task / "comm").read_text().strip()
            kernel_thread = not (task.parent.parent / "cmdline").read_bytes()
        except (OSError, ValueError):
            continue  # gone meanwhile
        if kernel_thread:
            continue  # the kernel's own (watchdogd, threaded IRQs): there on every run
        found.append({"comm": comm, "tid": tid, "prio": prio, "cpus": cpus})
    return found


def clean(window: dict[str, Any], cpus: list[int], prio: int) -> bool:
    """No foreign real-time thread at ``prio`` or above could run on the window's CPUs
    (one below it is preempted by the engine; one at it runs until it sleeps)."""
    return not any(t["prio"] >= prio and set(t["cpus"]) & set(cpus) for t in window["foreign_rt"])
