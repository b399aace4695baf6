"""The RT set-up reports every refused step as degradation (failure 8 of issue 11:
pinning to a CPU the host lacks was refused while the status said degraded: false)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap


def test_refused_pinning_is_degraded_with_the_reason() -> None:
    cpu = (os.cpu_count() or 1) + 5  # a CPU this host does not have
    code = textwrap.dedent(
        f"""
        import json
        from aicd.engine.config import RealtimeConfig
        from aicd.engine.rt import setup_realtime
        from aicd.engine.engine import status_from
        from aicd.engine import kernels as K
        cfg = RealtimeConfig(cpu={cpu}, lock_memory=False, dma_latency_zero=False,
                             sched_fifo_priority=1)
        rep = setup_realtime(cfg)
        si, sf = K.new_state(100_000)
        st = status_from(si, sf, {{"rt": rep}}, 0)
        print(json.dumps({{"rep": rep, "rt_degraded": st["rt_degraded"]}}))
        """
    )
    # a child process: the set-up changes the scheduling of whoever runs it
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    rep = doc["rep"]
    assert rep["cpu"] is None and rep["degraded"] is True and doc["rt_degraded"] is True
    pinning = [r for r in rep["degraded_reasons"] if r.startswith(f"pinning to CPU {cpu} ")]
    assert len(pinning) == 1 and pinning[0] in rep["warnings"]
    assert "refused" in pinning[0]
