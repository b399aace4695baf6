"""What aicctl's commands share: exit codes, the usage error, and the output sink
(human text through a formatter, or the exact result as one JSON line)."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any, TextIO

EXIT_OK, EXIT_NOT_MET, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(Exception):
    pass


class Output:
    def __init__(self, as_json: bool, out: TextIO, err: TextIO, stdin: TextIO) -> None:
        self.as_json = as_json
        self.out = out
        self.err = err
        self.stdin = stdin

    def result(self, value: Any, human: Callable[[Any], str]) -> None:
        if self.as_json:
            self.out.write(json.dumps(value) + "\n")
        else:
            self.out.write(human(value) + "\n")
        self.out.flush()
