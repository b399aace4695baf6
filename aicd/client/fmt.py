"""Human text for aicctl: numbers rounded for people, one line per event, status with
every warning the JSON has. ``--json`` output never passes through here (it stays exact).

Rounding (:func:`num`): integers as they are; other numbers to ``sig`` significant
digits (3 by default), never in exponent form between 1e-4 and 10**sig, whole numbers
from 10**sig up (``4235.96 -> 4236``, ``0.11639259900000001 -> 0.116``). Fractions
print as percent to 2 significant digits (``7.59e-05 -> 0.0076 %``).
"""

from __future__ import annotations

import json
import re
from typing import Any

EVENT_WIDTH = 8  # the kind column of ``aicctl watch``
LIST_ITEMS = 8  # list values in events show this many items, then "+N more"


def num(value: Any, sig: int = 3) -> str:
    """A number as a person reads it (see the module header); anything else via str."""
    if isinstance(value, bool) or value is None:
        return {True: "yes", False: "no", None: "-"}[value]
    if isinstance(value, int):
        return str(value)
    if not isinstance(value, float):
        return str(value)
    if value != value or value in (float("inf"), float("-inf")):
        return str(value)
    if abs(value) >= 10**sig:
        return f"{value:.0f}"
    text = f"{value:.{sig}g}"
    return "0" if text in ("-0", "0") else text


def percent(fraction: Any) -> str:
    if not isinstance(fraction, int | float) or isinstance(fraction, bool):
        return str(fraction)
    return f"{num(float(fraction) * 100.0, 2)} %"


_PREFIX = re.compile(r"([A-Za-z0-9_.\- ]{1,40}): ")


def one_prefix(message: str) -> str:
    """Drop a leading ``name: `` that repeats (``record start: record.start: x`` ->
    ``record.start: x``; ``can-servo: can-servo: x`` -> ``can-servo: x``)."""
    while True:
        first = _PREFIX.match(message)
        if first is None:
            return message
        second = _PREFIX.match(message, first.end())
        if second is None or _norm(first.group(1)) != _norm(second.group(1)):
            return message
        message = message[first.end() :]


def _norm(name: str) -> str:
    return re.sub(r"[ ._-]+", ".", name.strip().lower())


# --- motion --------------------------------------------------------------------------


def fmt_done(r: dict[str, Any]) -> str:
    met = "met" if r.get("met") else f"NOT met ({r.get('reason')})"
    settle = r.get("settling_s")
    settle_txt = f", {num(settle)} s" if isinstance(settle, int | float) else ""
    return (
        f"{met}: y={num(r.get('y'))} r={num(r.get('reference'))} "
        f"in {r.get('pulses')} pulses{settle_txt}"
    )


def fmt_run(r: dict[str, Any]) -> str:
    text = f"{r.get('met_count')}/{r.get('count')} met"
    if r.get("met"):
        return text
    return text + f" (not all met{', ' + str(r['reason']) if r.get('reason') else ''})"


def fmt_detached(label: str, r: dict[str, Any]) -> str:
    queued = " (queued)" if r.get("queued") else ""
    return f"accepted: {label} #{r.get('cmd_id')}{queued}"


def progress_part(progress: Any, reference: Any = None) -> str:
    """``training pulse 3/10`` or ``reference 2/5: 1500`` ('' when nothing is known)."""
    p = progress if isinstance(progress, dict) else {}
    text = ""
    if p.get("count") is not None:
        text = f"{p.get('what') or 'step'} {p.get('done', 0)}/{p.get('count')}"
    if reference is not None:
        text += f": {num(reference)}" if text else f"reference {num(reference)}"
    return text


def fmt_progress(ev: dict[str, Any], label: str = "") -> str:
    """One line for a waiting request's ``progress`` notification. ``ahead`` counts the
    motions before this one, the running one (``waiting_for``) included."""
    part = progress_part(ev.get("progress"), ev.get("reference"))
    kind = ev.get("motion") or label
    me = f"{kind} #{ev.get('cmd_id')}" if kind else f"#{ev.get('cmd_id')}"
    if ev.get("state") == "queued":
        ahead = ev.get("ahead") or 0
        text = f"waiting for {ev['waiting_for']}" if ev.get("waiting_for") else f"{me} queued"
        if isinstance(ahead, int) and ahead > 1:
            text += f" ({ahead} ahead)"
        return f"{text}: {part}" if part else text
    return f"{me}: {part}" if part else f"{me} running"


def fmt_motion(m: dict[str, Any]) -> str:
    """Status ``motion``: ``train #1: training pulse 3/10``, ``run #8: reference 2/5: 1500``."""
    me = f"{m.get('kind')} #{m.get('cmd_id')}"
    progress = m.get("progress")
    if not isinstance(progress, dict) and m.get("count") is not None:
        what = m.get("what") or ("reference" if m.get("kind") != "train" else None)
        # (an older daemon counts a training as one step and says no "what": nothing shown)
        progress = (
            {"what": what, "done": m.get("done", 0), "count": m.get("count")} if what else None
        )
    part = progress_part(progress, m.get("reference"))
    return f"{me}: {part}" if part else me


def _queue_item(item: Any) -> str:
    if isinstance(item, dict):
        return f"{item.get('kind')} #{item.get('cmd_id')}"
    return str(item)


# --- status --------------------------------------------------------------------------


def status_warnings(s: dict[str, Any]) -> list[str]:
    """Every warning: the daemon's ``warnings`` list when it sends one, else (an older
    daemon) what its status shows: failing saves, a map from a backup, no map, recording
    errors, real time degraded, a reload that needs a restart."""
    if isinstance(s.get("warnings"), list):
        return [str(w) for w in s["warnings"]]
    eng = s.get("engine") or {}
    mp = s.get("map") or {}
    rec = s.get("recording") or {}
    rt: dict[str, Any] = eng["rt"] if isinstance(eng.get("rt"), dict) else {}
    reload = (s.get("config") or {}).get("reload") or {}
    derived: list[str] = []
    if mp.get("last_error"):
        derived.append(f"map save failing: {mp['last_error']}")
    path = mp.get("path")
    if isinstance(path, str) and path and not path.endswith("map.json"):
        derived.append(f"map loaded from a backup: {path}")
    if mp.get("source") == "none" and s.get("method") == "aic":
        derived.append("no map: aicctl map train to train")
    if rec.get("error"):
        derived.append(f"recording error: {rec['error']}")
    if rt.get("degraded"):
        reasons = (
            [str(rt["reason"])] if rt.get("reason") else list(map(str, rt.get("warnings") or []))
        )
        why = "; ".join(reasons) or "see the daemon log"
        derived.append(f"real-time degraded: {why}")
    needed = reload.get("restart_needed")
    if needed:
        keys = ", ".join(map(str, needed)) if isinstance(needed, list) else str(needed)
        derived.append(f"config reload: restart needed for {keys}")
    return derived


def fmt_status(s: dict[str, Any]) -> str:
    eng = s.get("engine") or {}
    mp = s.get("map") or {}
    rec = s.get("recording") or {}
    offset = s.get("position_offset_counts", s.get("offset_counts", eng.get("offset_counts")))
    lines = [
        f"state      {s.get('state')} (engine {s.get('engine_state')})",
        f"method     {s.get('method')}",
        f"position   {num(s.get('position_counts'))} counts"
        + (f" (offset {num(offset)})" if offset else ""),
    ]
    if s.get("enabled", eng.get("enabled")) is False:
        lines.append("enabled    no (output zero; aicctl enable)")
    if s.get("fault"):
        f = s["fault"]
        lines.append(f"FAULT      {f.get('reason')}: {f.get('detail', '')}")
    m = s.get("motion")
    lines.append("motion     " + (fmt_motion(m) if isinstance(m, dict) else "idle"))
    queue = s.get("queue")
    if isinstance(queue, list) and queue:
        lines.append("queue      " + ", ".join(_queue_item(q) for q in queue))
    age = mp.get("last_save_age_s")
    age_txt = f", saved {num(age, 2)} s ago" if isinstance(age, int | float) else ""
    lines.append(
        f"map        {mp.get('source')}{age_txt}"
        + (f", REFUSED: {mp['refused']}" if mp.get("refused") else "")
    )
    warnings = status_warnings(s)
    for problem in mp.get("problems") or []:
        if str(problem) not in warnings:  # a daemon's warnings repeat its recent ones
            lines.append(f"  problem  {problem}")
    lines.append(
        "recording  "
        + (
            f"{rec.get('name')} ({rec.get('samples_written')} samples, "
            f"{rec.get('samples_dropped')} dropped)"
            if rec.get("active")
            else "off"
        )
    )
    if "late_fraction" in eng:
        lat = eng.get("lateness_us") or {}
        lat_txt = (
            f" (lateness p99 {num(lat.get('p99'))} us, max {num(lat.get('max'))} us)"
            if isinstance(lat, dict) and lat
            else ""
        )
        lines.append(f"late_fraction {percent(eng['late_fraction'])}{lat_txt}")
    for key in ("overruns", "sched"):
        if key in eng:
            lines.append(f"{key:<10} {num(eng[key])}")
    if "sample_drops" in eng:
        lines.append(f"drops      {num(eng['sample_drops'])} samples")
    srv = s.get("server") or {}
    lines.append(f"clients    {srv.get('clients')}")
    reload = (s.get("config") or {}).get("reload") or {}
    if reload.get("ok") is False:
        lines.append(f"reload     FAILED: {str(reload.get('message')).splitlines()[0]}")
    lines += [f"warning: {w}" for w in warnings]
    return "\n".join(lines)


def fmt_map(r: dict[str, Any]) -> str:
    m = r.get("map")
    if not m:
        return f"no map (source {r.get('source')})"
    rows = [f"map ({r.get('source')}, interp {m.get('interp')}, A={num(m.get('a'), 4)})"]
    rows.append(f"{'d [counts]':>14} {'p [us]':>14} {'d/p^2':>12}")
    for d, p in zip(m.get("d_counts", []), m.get("p_us", []), strict=False):
        ratio = d / (p * p) if p else 0.0
        rows.append(f"{d:>14.6g} {p:>14.6g} {ratio:>12.4g}")
    return "\n".join(rows)


def fmt_law(r: dict[str, Any]) -> str:
    head = f"{r.get('method')}: source {r.get('source')}"
    if r.get("path"):
        head += f", file {r['path']}" + (" (save pending)" if r.get("dirty") else "")
    state = r.get("state")
    if state is None:
        return f"{head}\nno state learned"
    return f"{head}\nfingerprint {r.get('fingerprint')}\n{json.dumps(state, sort_keys=True)}"


# --- events (aicctl watch) -----------------------------------------------------------


def _value(v: Any) -> str:
    if isinstance(v, list):
        items = [_value(x) for x in v[:LIST_ITEMS]]
        more = f" +{len(v) - LIST_ITEMS} more" if len(v) > LIST_ITEMS else ""
        return "[" + ",".join(items) + more + "]"
    if isinstance(v, dict):
        return "{" + ",".join(f"{k}={_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, str):
        return v if v and not re.search(r"\s", v) else json.dumps(v)
    return num(v)


def _fields(ev: dict[str, Any], skip: set[str]) -> str:
    return " ".join(f"{k}={_value(v)}" for k, v in ev.items() if k not in skip)


def fmt_event(ev: dict[str, Any]) -> str:
    """One line per event: ``<kind padded to 8> <what it says>``, numbers rounded."""
    kind = str(ev.get("kind"))
    t = ev.get("t")
    tail = f" t={t:.3f}" if isinstance(t, int | float) and not isinstance(t, bool) else ""
    if kind == "pulse":
        flags = [f for f in ("late", "clamped", "training", "settle_timeout") if ev.get(f)]
        body = (
            f"r={num(ev.get('r'))} y_i={num(ev.get('y_i'))} e_i={num(ev.get('e_i'))} "
            f"p={num(ev.get('p_us'))} us e_f={num(ev.get('e_f'))} t_f={num(ev.get('t_f_s'))} s"
            + "".join(f" {f.upper()}" for f in flags)
        )
    elif kind == "done":
        body = f"#{ev.get('cmd_id')} " + fmt_done(ev)
    elif kind == "fault":
        body = f"{ev.get('reason')}: {ev.get('detail')} (y={num(ev.get('y'))})"
    elif kind == "status":
        m = ev.get("motion")
        body = (
            f"{ev.get('state')} engine={ev.get('engine_state')} "
            f"y={num(ev.get('position_counts'))}"
            + (f" motion={fmt_motion(m)}" if isinstance(m, dict) else "")
        )
        tail = ""
    elif kind == "progress":
        body = fmt_progress(ev)
    else:
        body = _fields(ev, {"kind", "ev", "t"})
    return f"{kind:<{EVENT_WIDTH}} {body}{tail}".rstrip()
