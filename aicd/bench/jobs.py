"""Run the study's (method, tolerance) jobs: random order, parallel, resumable, seeded.

Each job is independent and deterministic: its seed is derived from the study seed and
the job's name only (not its position or worker), so ``--jobs 1`` and ``--jobs 2`` give
identical records. A finished job leaves ``raw/<method>_tol<tol>.csv`` (written
atomically); a rerun with the same ``--out`` skips finished jobs, so an interrupted
study continues where it stopped. Progress (settles done, ETA) goes to stderr.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aicd.bench.settling import SettleRecord, read_records, write_records


@dataclass(frozen=True)
class JobSpec:
    preset: str
    method: str
    tol: int
    settles: int
    seed: int
    pid_cap_s: float = 2.0

    @property
    def stem(self) -> str:
        return f"{self.method}_tol{self.tol}"


def job_seed(study_seed: int, method: str, tol: int) -> int:
    digest = hashlib.sha256(f"{study_seed}/{method}/{tol}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def plan_jobs(
    preset: str,
    methods: Sequence[str],
    tols: Sequence[int],
    settles: int,
    seed: int,
    *,
    paired: bool = False,
) -> list[JobSpec]:
    """Every method x tolerance, in a random order drawn from ``seed`` (as the source did).

    By default each job draws its own trajectory and plant seed, as the source's runs did;
    ``paired`` gives every method the same trajectory and plant at a tolerance, so methods
    can be compared reference by reference.
    """
    jobs = [
        JobSpec(preset, m, t, settles, job_seed(seed, "paired" if paired else m, t))
        for m in methods
        for t in tols
    ]
    order = np.random.default_rng(seed).permutation(len(jobs))
    return [jobs[i] for i in order]


JobFn = Callable[[JobSpec, Callable[[int], None]], list[SettleRecord]]


class _Progress:
    def __init__(self, total: int, stream: Any = sys.stderr) -> None:
        self.total = max(total, 1)
        self.done = 0
        self.t0 = time.monotonic()
        self.stream = stream
        self._last = 0.0

    def add(self, n: int, force: bool = False) -> None:
        self.done += n
        now = time.monotonic()
        if not force and now - self._last < 0.5:
            return
        self._last = now
        frac = min(self.done / self.total, 1.0)
        elapsed = now - self.t0
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
        self.stream.write(
            f"\r[{bar}] {self.done}/{self.total} settles  {elapsed:5.0f} s  ETA {eta:5.0f} s"
        )
        self.stream.flush()

    def close(self) -> None:
        self.add(0, force=True)
        self.stream.write("\n")


def _worker(fn: JobFn, spec: JobSpec, queue: Any) -> list[SettleRecord]:
    return fn(spec, queue.put)


def run_jobs(
    jobs: Sequence[JobSpec], raw_dir: Path, fn: JobFn, workers: int
) -> dict[tuple[str, int], list[SettleRecord]]:
    """Run the unfinished jobs (``workers`` processes), return every job's records."""
    raw_dir.mkdir(parents=True, exist_ok=True)
    results: dict[tuple[str, int], list[SettleRecord]] = {}
    todo = []
    for spec in jobs:
        path = raw_dir / f"{spec.stem}.csv"
        if path.exists():
            results[(spec.method, spec.tol)] = read_records(path)
        else:
            todo.append(spec)
    progress = _Progress(sum(s.settles for s in todo))
    if not todo:
        return results
    if workers <= 1:
        for spec in todo:
            recs = fn(spec, progress.add)
            write_records(raw_dir / f"{spec.stem}.csv", recs)
            results[(spec.method, spec.tol)] = recs
        progress.close()
        return results
    ctx = mp.get_context("spawn")  # numba and fork do not mix reliably
    with ctx.Manager() as manager:
        queue = manager.Queue()
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            futures = {pool.submit(_worker, fn, spec, queue): spec for spec in todo}
            pending = set(futures)
            while pending:
                while not queue.empty():
                    progress.add(queue.get())
                finished = [f for f in pending if f.done()]
                for fut in finished:
                    pending.discard(fut)
                    spec = futures[fut]
                    recs = fut.result()
                    write_records(raw_dir / f"{spec.stem}.csv", recs)
                    results[(spec.method, spec.tol)] = recs
                if pending:
                    time.sleep(0.2)
        while not queue.empty():
            progress.add(queue.get())
    progress.close()
    return results
