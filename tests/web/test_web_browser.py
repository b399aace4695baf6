"""The web view in a real browser: headless Chromium (Debian's, through the system
chromedriver) on ``aicd web`` on a real ``aicd run`` (the simulated ECP 220 in real time).

Order matters (one daemon, two web processes and one browser for the module): load,
samples during a move, a move from the page, the read-only page, a daemon restart.
Skipped, with the reason, where chromium, chromedriver or selenium are missing.
``AICD_WEB_SCREENSHOT=docs/web-move.png`` keeps the screenshot of the page's move.
"""

from __future__ import annotations

import os
import shutil
import signal
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from webproc import TOKEN, WebProcess, write_token

from aicd.web import browser
from aicd.web.processes import DaemonProcess

pytestmark = [pytest.mark.slow]
REASON = browser.missing()
if REASON is not None:
    pytestmark.append(pytest.mark.skip(reason=f"browser tests need a headless browser: {REASON}"))


class Rig:
    def __init__(self, root: Path) -> None:
        self.root = root
        self.daemon = DaemonProcess(root)
        self.daemon.start()
        started: list[WebProcess] = []
        try:  # a rig that fails half-way leaves no process behind
            token = str(write_token(root))
            self.control = WebProcess(self.daemon.socket, root, "--token-file", token)
            started.append(self.control)
            self.readonly = WebProcess(self.daemon.socket, root)
            started.append(self.readonly)
            self.driver = browser.headless_chromium()
        except BaseException:
            for w in started:
                w.stop()
            self.daemon.stop()
            raise

    def open(self, web: WebProcess, token: bool) -> None:
        self.driver.get(web.url + (f"#token={TOKEN}" if token else ""))
        self.wait(lambda: self.stats()["hellos"] >= 1 and self.stats()["daemonConnected"], "hello")

    def stats(self) -> dict[str, Any]:
        return browser.stats(self.driver)

    def js(self, script: str) -> Any:
        return self.driver.execute_script(script)

    def wait(self, cond: Callable[[], Any], what: str, timeout_s: float = 60.0) -> Any:
        deadline = time.monotonic() + timeout_s
        while True:
            value = cond()
            if value:
                return value
            if time.monotonic() > deadline:
                raise AssertionError(
                    f"timed out waiting for {what}; page stats {self.stats()}; "
                    f"the control view's log: {self.control.log()[-1500:]}; "
                    f"the read-only view's log: {self.readonly.log()[-1500:]}; "
                    f"the daemon's log: {self.daemon.log.read_text()[-2000:]}"
                )
            time.sleep(0.1)

    def close(self) -> None:
        self.driver.quit()
        for w in (self.control, self.readonly):
            w.stop()
        self.daemon.stop()


@pytest.fixture(scope="module")
def rig() -> Iterator[Rig]:
    root = Path(tempfile.mkdtemp(prefix="aicw-b-"))
    r = Rig(root)
    try:
        yield r
    finally:
        r.close()
        shutil.rmtree(root, ignore_errors=True)


def test_page_loads_without_console_errors(rig: Rig) -> None:
    rig.open(rig.control, token=True)
    rig.wait(lambda: rig.stats()["chunks"] >= 3, "sample chunks")
    assert browser.console_errors(rig.driver) == []
    assert rig.driver.find_element("id", "mode").text == "control"
    assert rig.driver.find_element("id", "stop").is_displayed()


def page_effort_peak(rig: Rig, t0: float) -> float:
    """max |effort| of the page's scope bins after engine time t0 (s)."""
    return float(
        rig.js(
            f"""let m = 0; for (let i = 0; i < ring.n; i++) {{
              if (ringAt("t", i) < {t0}) continue;
              m = Math.max(m, Math.abs(ringAt("emax", i)), Math.abs(ringAt("emin", i))); }}
            return m;"""
        )
    )


def test_scope_receives_samples_while_a_move_runs(rig: Rig) -> None:
    st = rig.daemon.call("status")
    t0 = float(st["engine"]["t_s"])
    bins0 = rig.stats()["bins"]
    done = rig.daemon.call("move", {"reference": st["position_counts"] + 1500, "tolerance": 2})
    assert done["met"] is True, done
    # the page holds bins of the move: its pulses are in them (effort was non-zero)
    rig.wait(lambda: page_effort_peak(rig, t0) > 0.05, "the move's pulses in the scope")
    assert rig.stats()["bins"] > bins0
    assert rig.js("return ringAt('t', ring.n - 1)") > t0


def test_a_move_from_the_page_completes_and_shows_in_the_pulse_table(rig: Rig) -> None:
    d = rig.driver
    start = int(rig.daemon.call("status")["position_counts"])
    target = start - 2500
    ref = d.find_element("id", "move-ref")
    ref.clear()
    ref.send_keys(str(target))
    d.find_element("id", "move-go").click()
    row = rig.wait(
        lambda: [
            r.text
            for r in d.find_elements("css selector", "#pulses tbody tr.done")
            if r.text.split()[1:2] == [str(target)]
        ],
        "the move's result row",
    )
    assert "met" in row[0], row
    pulses = [
        r.text.split()
        for r in d.find_elements("css selector", "#pulses tbody tr:not(.done)")
        if r.text.split()[1:2] == [str(target)]
    ]
    assert pulses, "no pulse rows for the move"
    last = rig.daemon.call("status")["last_done"]
    assert last["reference"] == target and last["met"] is True
    # the scope zoomed onto the move (paused) for the picture
    cmd_id = int(pulses[0][0])
    frames = rig.stats()["frames"]
    assert rig.js(f"return zoomToMove({cmd_id})") is True
    rig.wait(lambda: rig.stats()["frames"] > frames, "the zoomed frame")
    # the move's pulses go either way (this one starts negative and may never reverse):
    # the largest effort of either sign
    peak = rig.js(
        "const n = plots.scope.eff.data[0].length;"
        "const hi = Array.from(cols.emax.subarray(0, n)).filter(isFinite);"
        "const lo = Array.from(cols.emin.subarray(0, n)).filter(isFinite);"
        "return Math.max(...hi.map(Math.abs), ...lo.map(Math.abs))"
    )
    assert peak > 0.05, "the zoomed scope shows no pulse"
    shot = os.environ.get("AICD_WEB_SCREENSHOT")
    d.save_screenshot(shot or str(rig.root / "web-move.png"))
    rig.js("setPaused(false)")
    assert browser.console_errors(d) == []


def test_a_read_only_page_cannot_move(rig: Rig) -> None:
    before = rig.daemon.call("status")
    rig.open(rig.readonly, token=False)
    d = rig.driver
    assert d.find_element("id", "mode").text == "read-only"
    assert not d.find_element("id", "controls").is_displayed()
    assert not d.find_element("id", "stop").is_displayed()
    assert d.find_element("id", "readonly-note").is_displayed()
    # even a hand-made request from this page, with the right token, is refused
    status = d.execute_async_script(
        f"""const done = arguments[arguments.length - 1];
        fetch('/api/move', {{method: 'POST', headers: {{'Authorization': 'Bearer {TOKEN}'}},
          body: JSON.stringify({{reference: {before["position_counts"] + 100}}})}})
          .then(r => r.json().then(b => done([r.status, b.error.code])));"""
    )
    assert status == [403, "read_only"]
    after = rig.daemon.call("status")
    assert after["last_done"] == before["last_done"] and after["pulses"] == before["pulses"]
    browser.console_errors(d)  # the 403 above is logged by the browser; clear it


def test_frames_are_drawn_between_data_messages(rig: Rig) -> None:
    """The scope draws on requestAnimationFrame, not per message: with the view's process
    stopped (SIGSTOP: no message can reach the page) the page goes on drawing frames."""
    rig.open(rig.control, token=True)
    rig.wait(lambda: rig.stats()["chunks"] >= 3, "sample chunks")
    os.kill(rig.control.proc.pid, signal.SIGSTOP)
    try:
        rig.wait(lambda: rig.stats()["framesSinceMessage"] >= 5, "frames with no message")
    finally:
        os.kill(rig.control.proc.pid, signal.SIGCONT)
    chunks = rig.stats()["chunks"]
    rig.wait(lambda: rig.stats()["chunks"] > chunks, "the stream again")
    assert browser.console_errors(rig.driver) == []


def test_the_frame_counter_counts_drawn_frames(rig: Rig) -> None:
    """Paused, the scope draws nothing: the counter stands still while messages and
    animation frames go on; it moves again once the scope is live."""
    rig.open(rig.control, token=True)
    rig.wait(lambda: rig.stats()["frames"] >= 3, "frames")
    rig.driver.find_element("id", "pause").click()
    paused = rig.stats()
    rig.wait(
        lambda: (
            rig.stats()["messages"] >= paused["messages"] + 10
            and rig.stats()["rafs"] >= paused["rafs"] + 10
            and rig.stats()["fps"] == 0
        ),
        "messages, animation frames and a 0 fps second while paused",
    )
    still = rig.stats()
    assert still["frames"] == paused["frames"], (paused, still)
    assert rig.driver.find_element("id", "scope-info").text.startswith("0 fps")
    rig.driver.find_element("id", "live").click()
    rig.wait(lambda: rig.stats()["frames"] > still["frames"], "frames once live again")


def test_the_page_recovers_after_a_daemon_restart(rig: Rig) -> None:
    rig.open(rig.control, token=True)
    d = rig.driver
    rig.daemon.stop()
    rig.wait(lambda: not rig.stats()["daemonConnected"], "the page to see the daemon gone")
    banner = d.find_element("id", "banner")
    assert banner.is_displayed() and "reconnecting" in banner.text
    chunks = rig.stats()["chunks"]
    rig.daemon.start()  # same state dir: the map comes from disk
    rig.wait(lambda: rig.stats()["daemonConnected"], "the page to reconnect", timeout_s=90)
    rig.wait(lambda: rig.stats()["chunks"] > chunks + 3, "samples after the restart")
    assert not d.find_element("id", "banner").is_displayed()
    assert rig.control.get_json("/api/status")[1]["web"]["daemon"]["connects"] == 2
    assert browser.console_errors(d) == []
