"""The dragon as a value: how many benches, how long, how wide, where the holes are.

Every length the model needs (the link between two handles of a bench, the
rectangle a bench covers) is derived from these few numbers, so another dragon
is another ``Dragon`` value, not another piece of code.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

from formulation.validation import check_fields, spec

MAX_BENCHES = 5000
"""Most benches accepted: the NLP has (benches + 1) x times variables, and 5000 benches
already make a million at 200 times."""
MAX_LENGTH = 100.0
"""Longest bench (m) accepted; the checks' absolute tolerances assume lengths of metres."""


def _length(default: float, help: str, high: float = MAX_LENGTH) -> field:
    return field(default=default, metadata=spec(help, "m", 0.0, high))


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

    n_benches: int = field(
        default=223,
        metadata=spec(
            "number of benches, head and tail included",
            low=2,
            high=MAX_BENCHES,
            low_open=False,
            kind=int,
        ),
    )
    head_length: float = _length(3.41, "length of the head bench")
    body_length: float = _length(2.20, "length of every body bench")
    tail_length: float = _length(2.20, "length of the tail bench")
    width: float = _length(0.30, "width of every bench", high=10.0)
    hole_offset: float = _length(0.275, "distance of each hole's centre from its bench end")

    def __post_init__(self) -> None:
        check_fields(self)
        shortest = min(self.head_length, self.body_length, self.tail_length)
        if 2 * self.hole_offset >= shortest:
            raise ValueError(
                "hole_offset must be in (0, shortest bench length / 2) = "
                f"(0, {shortest / 2}) m, got {self.hole_offset!r}"
            )

    @classmethod
    def from_fields(cls, **values: object) -> Dragon:
        """A dragon from some of its fields; the tail follows ``body_length`` unless given.

        So ``Dragon.from_fields(body_length=2.0)`` has a 2.0 m tail too: the
        contest's tail is a body bench, and a scenario file or CLI option that
        changes the body means the tail unless ``tail_length`` says otherwise.
        """
        if "body_length" in values and "tail_length" not in values:
            values = {**values, "tail_length": values["body_length"]}
        return cls(**values)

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


def prefix_dragon(dragon: Dragon, n_benches: int) -> Dragon:
    """The first ``n_benches`` benches of ``dragon`` (same links, bench shapes).

    The chain is solved from the head backwards, so whatever depends on the
    first handles only (a handle's speed, a pair of front benches) can be
    computed on this shorter dragon.
    """
    if n_benches >= dragon.n_benches:
        return dragon
    return replace(dragon, n_benches=n_benches, tail_length=dragon.body_length)
