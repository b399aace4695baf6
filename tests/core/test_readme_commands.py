"""The README's tour, run as written: every ``$`` line between the README's
``<!-- readme-commands: begin ... -->`` and ``<!-- readme-commands: end -->`` markers.

Each command runs verbatim through ``bash -c`` in a scratch directory that holds only
``config`` and ``.venv`` (symlinks to this checkout's config and to the venv running the
tests), in order, with the environment a terminal would carry from one line to the next
(``export`` and ``. .venv/bin/activate`` persist, as in the user's shell). So the tour's
``aicd run --config config/sim.yaml ... &`` starts a real daemon (supervisor and
real-time engine process on the simulated ECP 220) on a socket inside the scratch
directory, and every ``aicctl`` line talks to it over that socket through
``$AICD_SOCKET``. ``aicctl`` needs the daemon, and ``aicd run`` always runs the engine in
real time, so those lines run in real time; ``aicd demo`` and ``aicd check`` need no
daemon, and ``aicd demo`` runs in virtual time.

What a line expects:

* exit status 0, or N when the line ends in ``# exits N``;
* the output lines printed under it in the README, in that order, each matching a whole
  line of the command's output (stdout and stderr together) after every number is
  generalised to "a number" and every run of spaces to "some spaces"; a line ``...``
  stands for lines left out. So the README may not show an output the command no longer
  prints.

Lines the test treats specially, as a user would:

* a line ending in ``&`` (the daemon) runs in the background, ``exec``-ed by bash so that
  it is the job itself, as in a terminal. The test then waits, as the README tells the
  reader to, until ``status`` says the engine is idle and the map was trained and saved;
* ``kill %1`` (the shell's first background job, i.e. the daemon) sends it SIGTERM, and
  the daemon must exit 0 with the map on disk;
* a line ending in ``# until Ctrl-C`` runs in the background (also ``exec``-ed) from the
  moment the daemon counts it as a subscriber until the next command has finished and
  it has printed what the README shows; then it gets SIGINT and must exit 0.

Not run here: the README's two top commands. ``./scripts/test.sh`` is this suite itself;
``./scripts/demo.sh`` (set-up plus the same daemon and aicctl steps) is checked by hand
on a fresh clone.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

from aicd.client import AicdClient, ConnectionFailed

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
README = REPO / "README.md"
BEGIN = "<!-- readme-commands: begin"
END = "<!-- readme-commands: end -->"
#: What the tour must keep showing (issue 16): one line at least for each of these.
TOUR_SUBCOMMANDS = (
    "status", "move", "run", "jog", "position", "disable", "enable", "map", "record", "watch",
    "stop",
)  # fmt: skip
COMMAND_TIMEOUT_S = 180.0
DAEMON_READY_TIMEOUT_S = 180.0
NUMBER = re.compile(r"[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
EXITS = re.compile(r"#\s*exits\s+(\d+)\s*$")
UNTIL_INTERRUPT = re.compile(r"#\s*until Ctrl-C\s*$")
KILL_JOB_1 = re.compile(r"kill(?:\s+-(?:TERM|15))?\s+%1\s*$")


@dataclass
class Step:
    command: str
    expected: list[str] = field(default_factory=list)

    @property
    def background(self) -> bool:
        return self.command.rstrip().endswith("&") and not self.command.rstrip().endswith("&&")

    @property
    def until_interrupt(self) -> bool:
        return UNTIL_INTERRUPT.search(self.command) is not None

    @property
    def kills_job_1(self) -> bool:
        return KILL_JOB_1.fullmatch(self.command.strip()) is not None

    @property
    def exit_status(self) -> int:
        m = EXITS.search(self.command)
        return int(m.group(1)) if m else 0


def readme_steps(text: str) -> list[Step]:
    """The ``$`` lines of the console blocks between the markers, with the output shown."""
    assert text.count(BEGIN) == 1, f"README.md needs exactly one {BEGIN!r} marker"
    assert text.count(END) == 1, f"README.md needs exactly one {END!r} marker"
    region = text[text.index(BEGIN) : text.index(END)]
    steps: list[Step] = []
    in_block = False
    for line in region.splitlines():
        if line.startswith("```"):
            in_block = line.strip() == "```console"
            continue
        if not in_block:
            continue
        if line.startswith("$ "):
            steps.append(Step(line[2:]))
        elif steps:
            steps[-1].expected.append(line.rstrip())
        else:
            raise AssertionError(f"output before any command in a console block: {line!r}")
    return steps


def line_pattern(shown: str) -> re.Pattern[str]:
    """A shown output line as a pattern: numbers and runs of spaces generalised."""
    parts: list[str] = []
    pos = 0
    for m in NUMBER.finditer(shown):
        parts.append(re.escape(shown[pos : m.start()]))
        parts.append(NUMBER.pattern)
        pos = m.end()
    parts.append(re.escape(shown[pos:]))
    pattern = "".join(parts)
    pattern = re.sub(r"(?:\\ )+", r"\\s+", pattern)
    return re.compile(pattern)


def assert_shown(step: Step, output: str) -> None:
    actual = [line.rstrip() for line in output.splitlines()]
    i = 0
    for shown in step.expected:
        if shown.strip() in ("", "..."):
            continue
        pat = line_pattern(shown)
        while i < len(actual) and not pat.fullmatch(actual[i]):
            i += 1
        assert i < len(actual), (
            f"README: `{step.command}` shows {shown!r}, which its output no longer has "
            f"(in this order):\n{output}"
        )
        i += 1


class Tour:
    """The scratch directory, the shell environment carried between lines, the daemon."""

    def __init__(self, work: Path) -> None:
        self.work = work
        self.env_file = work.parent / "env"
        self.env = {k: v for k, v in os.environ.items() if k != "AICD_SOCKET"}
        self.env["HOME"] = str(work.parent)
        self.env["PWD"] = str(work)
        self.daemon: subprocess.Popen[bytes] | None = None
        self.daemon_log = work.parent / "daemon.log"

    def run(self, step: Step) -> subprocess.CompletedProcess[str]:
        # The command verbatim, then the shell's environment saved for the next line.
        script = f'{step.command}\n__rc=$?\nenv -0 > "{self.env_file}"\nexit $__rc\n'
        proc = subprocess.run(
            ["bash", "-c", script],
            cwd=self.work,
            env=self.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            timeout=COMMAND_TIMEOUT_S,
        )
        if self.env_file.exists():
            raw = self.env_file.read_bytes().split(b"\0")
            pairs = (item.decode().split("=", 1) for item in raw if b"=" in item)
            self.env = {k: v for k, v in pairs if not k.startswith("BASH_FUNC_")}
            self.env_file.unlink()
        return proc

    def start_background(self, step: Step, log: Path) -> subprocess.Popen[bytes]:
        with open(log, "wb") as out:  # the child keeps its own copy of the descriptor
            return subprocess.Popen(
                # `exec`: the command itself is the job, as in a terminal, so that the
                # signals below reach it and its exit status is its own
                ["bash", "-c", "exec " + step.command.rstrip().removesuffix("&")],
                cwd=self.work,
                env=self.env,
                stdout=out,
                stderr=subprocess.STDOUT,
                start_new_session=True,  # its own process group: signals reach it, not us
            )

    def socket(self) -> str:
        sock = self.env.get("AICD_SOCKET")
        assert sock, "the tour uses the daemon without AICD_SOCKET set"
        return sock if os.path.isabs(sock) else str(self.work / sock)

    def status(self) -> dict[str, object]:
        with AicdClient(self.socket(), timeout_s=10) as c:
            result: dict[str, object] = c.call("status")
            return result

    def subscribers(self) -> int:
        server = self.status().get("server")
        assert isinstance(server, dict)
        n = server.get("subscribers")
        assert isinstance(n, int)
        return n

    def wait_subscribed(self, before: int) -> None:
        """Until the daemon counts one more subscriber (the watcher) than before."""
        deadline = time.monotonic() + 30
        while True:
            if self.subscribers() > before:
                return
            assert time.monotonic() < deadline, "the watching command never connected"
            time.sleep(0.05)

    def wait_trained(self) -> None:
        """What the README asks the reader to wait for after starting the daemon."""
        assert self.daemon is not None
        sock = self.socket()
        deadline = time.monotonic() + DAEMON_READY_TIMEOUT_S
        last: dict[str, object] = {}
        while True:
            assert self.daemon.poll() is None, (
                f"the README's daemon exited {self.daemon.returncode}:\n{self.logs()}"
            )
            assert time.monotonic() < deadline, f"daemon never trained its map: {last}"
            try:
                with AicdClient(sock, timeout_s=5) as c:
                    last = c.call("status")
            except ConnectionFailed:
                time.sleep(0.2)
                continue
            mp = last.get("map") or {}
            assert isinstance(mp, dict)
            if (
                last.get("state") == "ready"
                and last.get("engine_state") == "idle"
                and mp.get("source") == "trained"
                and mp.get("last_save_age_s") is not None
            ):
                return
            assert last.get("engine_state") != "fault", f"engine fault at start-up: {last}"
            time.sleep(0.2)

    def logs(self) -> str:
        """The daemon's output, wherever the README sends it (the tail of each log)."""
        files = [self.daemon_log, *sorted(self.work.rglob("*.log"))]
        return "\n".join(f"--- {f.name}\n{f.read_text()[-3000:]}" for f in files if f.exists())

    def stop_daemon(self) -> int | None:
        if self.daemon is None or self.daemon.poll() is not None:
            return None if self.daemon is None else self.daemon.returncode
        os.killpg(self.daemon.pid, signal.SIGTERM)
        try:
            return self.daemon.wait(60)
        except subprocess.TimeoutExpired:
            os.killpg(self.daemon.pid, signal.SIGKILL)
            self.daemon.wait()
            return None


@pytest.fixture
def tour(tmp_path: Path) -> Iterator[Tour]:
    venv = Path(sys.prefix)
    assert (venv / "bin" / "activate").exists(), (
        f"the README's tour activates a venv; the tests run outside one ({sys.prefix})"
    )
    work = tmp_path / "work"
    work.mkdir()
    (work / "config").symlink_to(REPO / "config")
    (work / ".venv").symlink_to(venv)
    t = Tour(work)
    yield t
    t.stop_daemon()


def test_readme_marks_the_tour_and_keeps_its_subcommands() -> None:
    steps = readme_steps(README.read_text())
    commands = [s.command for s in steps]
    used = {m.group(1) for c in commands for m in re.finditer(r"\baicctl\s+(\w+)", c)}
    missing = [sub for sub in TOUR_SUBCOMMANDS if sub not in used]
    assert not missing, f"the README's tour no longer shows aicctl {missing}"
    assert sum(s.background for s in steps) == 1, "the tour starts exactly one daemon"
    assert sum(s.kills_job_1 for s in steps) == 1, "the tour stops the daemon with `kill %1`"
    assert any("config/sim.yaml" in c and "aicd run" in c for c in commands)


def test_line_pattern_generalises_numbers_and_spaces_only() -> None:
    pat = line_pattern("met: y=2000 r=2000 in 22 pulses, 1.046 s")
    assert pat.fullmatch("met: y=-5 r=-5 in 3 pulses, 0.2 s")
    assert not pat.fullmatch("NOT met (n_max): y=1339 r=1500 in 50 pulses")
    table = line_pattern("          1000        27849.4    1.289e-06")
    assert table.fullmatch("  -100   -5852.22 -2.92e-06")
    assert not table.fullmatch("  -100   -5852.22")


def test_readme_tour_runs_verbatim(tour: Tour) -> None:
    steps = readme_steps(README.read_text())
    interrupted: tuple[Step, subprocess.Popen[bytes], Path] | None = None
    for n, step in enumerate(steps):
        if step.background:
            tour.daemon = tour.start_background(step, tour.daemon_log)
            tour.wait_trained()
            continue
        if step.kills_job_1:
            assert tour.daemon is not None, "`kill %1` before the daemon was started"
            # SIGTERM -> output zero, map saved, exit 0
            assert tour.stop_daemon() == 0, tour.logs()
            assert_map_saved(tour, steps)
            continue
        if step.until_interrupt:
            log = tour.work.parent / f"step-{n}.log"
            before = tour.subscribers()
            interrupted = (step, tour.start_background(step, log), log)
            tour.wait_subscribed(before)  # before the next command makes its events
            continue
        proc = tour.run(step)
        assert proc.returncode == step.exit_status, (
            f"README: `{step.command}` exited {proc.returncode}, expected "
            f"{step.exit_status}:\n{proc.stdout}"
        )
        assert_shown(step, proc.stdout)
        if interrupted is not None:
            watched, wproc, wlog = interrupted
            interrupted = None
            deadline = time.monotonic() + 30
            shown = [line_pattern(x) for x in watched.expected if x.strip() not in ("", "...")]
            while not all(
                any(p.fullmatch(x.rstrip()) for x in wlog.read_text().splitlines()) for p in shown
            ):
                assert wproc.poll() is None, f"`{watched.command}` ended: {wlog.read_text()}"
                assert time.monotonic() < deadline, (
                    f"`{watched.command}` never printed what the README shows:\n" + wlog.read_text()
                )
                time.sleep(0.1)
            os.killpg(wproc.pid, signal.SIGINT)
            assert wproc.wait(30) == 0, f"`{watched.command}` after Ctrl-C: {wlog.read_text()}"
            assert_shown(watched, wlog.read_text())
    assert interrupted is None, "a `# until Ctrl-C` line must be followed by a command"
    assert tour.daemon is not None, "the tour never started the daemon"
    assert tour.daemon.poll() is not None, "the tour leaves the daemon running (no `kill %1`)"


def assert_map_saved(tour: Tour, steps: list[Step]) -> None:
    daemon_line = next(s.command for s in steps if s.background)
    state_dir = re.search(r"--state-dir\s+(\S+)", daemon_line)
    assert state_dir, f"the README's daemon line names no --state-dir: {daemon_line}"
    saved = json.loads((tour.work / state_dir.group(1) / "map.json").read_text())
    assert saved["record"]["state"], "no map saved on SIGTERM"
