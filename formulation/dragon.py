"""The dragon as a value: how many benches, how long, how wide, where the holes are.

Every length the model needs (the link between two handles of a bench, the
rectangle a bench covers) is derived from these few numbers, so another dragon
is another ``Dragon`` value, not another piece of code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np


def _require_positive(name: str, value: float) -> None:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


@dataclass(frozen=True)
class Dragon:
    """A chain of benches pinned together through their holes.

    Parameters
    ----------
    n_benches
        Number of benches, head and tail included (contest: 223).
    head_length
        Length of the head bench, bench 1, in metres (contest: 3.41 m).
    body_length
        Length of each body bench, benches 2 .. n-1, in metres (contest: 2.20 m).
    tail_length
        Length of the tail bench, bench n, in metres (contest: 2.20 m).
    width
        Width of every bench in metres (contest: 0.30 m).
    hole_offset
        Distance from a hole centre to the nearer end of its bench, in metres
        (contest: 0.275 m).

    Notes
    -----
    The handles are numbered 0 .. n_benches: handle 0 is the head's front
    handle, handle k (1 <= k <= n_benches - 1) is the front handle of bench
    k + 1, and handle n_benches is the tail's rear handle. Bench j (0-based)
    spans handles j and j + 1.
    """

    n_benches: int = 223
    head_length: float = 3.41
    body_length: float = 2.20
    tail_length: float = 2.20
    width: float = 0.30
    hole_offset: float = 0.275

    def __post_init__(self) -> None:
        if not isinstance(self.n_benches, int) or isinstance(self.n_benches, bool):
            raise ValueError(f"n_benches must be an integer >= 2, got {self.n_benches!r}")
        if self.n_benches < 2:
            raise ValueError(f"n_benches must be an integer >= 2, got {self.n_benches!r}")
        for name in ("head_length", "body_length", "tail_length", "width", "hole_offset"):
            _require_positive(name, getattr(self, name))
        shortest = min(self.head_length, self.body_length, self.tail_length)
        if 2 * self.hole_offset >= shortest:
            raise ValueError(
                "hole_offset must be in (0, shortest bench length / 2) = "
                f"(0, {shortest / 2}) m, got {self.hole_offset!r}"
            )

    @property
    def n_handles(self) -> int:
        """Number of handles: one more than the number of benches."""
        return self.n_benches + 1

    @cached_property
    def bench_lengths(self) -> np.ndarray:
        """Length of each bench in metres, head first (shape ``(n_benches,)``)."""
        lengths = np.full(self.n_benches, self.body_length)
        lengths[0] = self.head_length
        lengths[-1] = self.tail_length
        lengths.flags.writeable = False
        return lengths

    @cached_property
    def link_lengths(self) -> np.ndarray:
        """Distance between the two handle centres of each bench (``(n_benches,)``)."""
        links = self.bench_lengths - 2 * self.hole_offset
        links.flags.writeable = False
        return links

    @property
    def total_link_length(self) -> float:
        """Sum of all link lengths: how far the tail's rear handle trails at most."""
        return float(self.link_lengths.sum())


CONTEST_DRAGON = Dragon()
"""The contest's dragon: 223 benches, head 3.41 m, body and tail 2.20 m, 0.30 m wide."""
