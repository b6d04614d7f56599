"""A small progress display: one line per step, with its duration, on stderr."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TextIO


@dataclass
class Progress:
    """Prints ``[task] step ... 0.12 s`` lines and remembers every step's duration.

    Parameters
    ----------
    task
        Name shown in front of every line ("q1").
    stream
        Where to print; ``None`` keeps it silent but still times the steps.
    """

    task: str
    stream: TextIO | None = sys.stderr
    seconds: dict[str, float] = field(default_factory=dict)

    @contextmanager
    def step(self, name: str) -> Iterator[None]:
        """Time the enclosed block as step ``name`` and report it."""
        if self.stream is not None:
            print(f"[{self.task}] {name} ...", end="", file=self.stream, flush=True)
        started = time.perf_counter()
        try:
            yield
        except BaseException:
            if self.stream is not None:
                print(" failed", file=self.stream, flush=True)
            raise
        elapsed = time.perf_counter() - started
        self.seconds[name] = self.seconds.get(name, 0.0) + elapsed
        if self.stream is not None:
            print(f" {elapsed:.2f} s", file=self.stream, flush=True)

    def tick(self, mark: str = ".") -> None:
        """Show one unit of progress inside the current step (a dot per pitch, ...)."""
        if self.stream is not None:
            print(mark, end="", file=self.stream, flush=True)
