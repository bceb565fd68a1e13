"""Log blocks: the mapping's variables split within the protocol's limits, and their packets
merged back into one time-ordered stream of samples.

A log block carries at most 26 bytes of values at one period (10 ms steps, 10 ms to 2.55 s); a
Crazyflie holds 16 blocks.  :func:`plan_blocks` gives each stream its own blocks (a stream
wider than one block is split, its parts joined again on their time stamps by
:class:`SampleMerger`), every variable fetched as a float.

:class:`SampleMerger` takes packets as they arrive, unwraps their 24-bit ms time stamps, joins
a split stream's parts, and hands out whole samples in the order the batch path takes them:
time, then acceleration, attitude, barometer, power at equal times.  One link delivers packets
in the order the Crazyflie sent them, so once a packet stamped T has arrived every sample
before T has too: a sample is released as soon as a later one has arrived (and all at the end,
:meth:`SampleMerger.flush`).  A sample that arrives after a later one was released cannot be
taken in order; it is kept (for the record) and counted as late.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.live import crtp
from firefly_vlp.live.variables import STREAMS

#: Every variable is fetched as a 4-byte float (the firmware converts the stored type).
FETCH_AS = "float"
FETCH_BYTES = 4
#: cflib refuses more variables than this over all blocks.
MAX_VARIABLES = 128


@dataclass(frozen=True)
class BlockPlan:
    """One log block: the stream it carries, which part of it, its variables and period."""

    stream: str
    part: int
    variables: tuple[str, ...]
    period_ms: int

    @property
    def name(self) -> str:
        return f"{self.stream}.{self.part}"


def plan_blocks(streams: dict[str, tuple[str, ...]], periods_ms: dict[str, int]) -> list[BlockPlan]:
    """Blocks for ``streams`` (name -> variables): each within 26 bytes, at its stream's period."""
    per_block = crtp.MAX_LOG_VALUES // FETCH_BYTES
    plans = []
    for stream, names in streams.items():
        period = periods_ms[stream]
        steps = period // crtp.PERIOD_STEP_MS
        if period % crtp.PERIOD_STEP_MS or not 1 <= steps <= crtp.MAX_PERIOD_STEPS - 1:
            raise InputError(
                f"log period of {stream}: {period} ms; a Crazyflie logs in 10 ms steps from 10 to "
                f"{crtp.PERIOD_STEP_MS * (crtp.MAX_PERIOD_STEPS - 1)} ms"
            )
        for part, start in enumerate(range(0, len(names), per_block)):
            plans.append(BlockPlan(stream, part, tuple(names[start : start + per_block]), period))
    if len(plans) > crtp.LOG_MAX_BLOCKS:
        raise InputError(f"{len(plans)} log blocks needed, a Crazyflie holds {crtp.LOG_MAX_BLOCKS}")
    if sum(len(p.variables) for p in plans) > MAX_VARIABLES:
        raise InputError(f"more than {MAX_VARIABLES} log variables asked for")
    return plans


@dataclass(order=True)
class Sample:
    """One whole sample of a stream: time (full ms clock), and its logged values (k,)."""

    t_ms: int
    rank: int
    seq: int
    stream: str = field(compare=False)
    values: np.ndarray = field(compare=False)
    arrived_s: float = field(compare=False, default=0.0)
    late: bool = field(compare=False, default=False)


class SampleMerger:
    """Packets in, whole time-ordered samples out (see the module docstring)."""

    def __init__(self, plans: list[BlockPlan]) -> None:
        self._parts = {s: sum(1 for p in plans if p.stream == s) for s in {p.stream for p in plans}}
        self._fresh: dict[str, dict[int, tuple[int, list[float]]]] = {s: {} for s in self._parts}
        self._pending: list[Sample] = []
        self._seq = 0
        self._reference_ms: int | None = None
        self._horizon_ms: int | None = None
        self._released: tuple[int, int] | None = None
        self.late = 0

    def add(self, plan: BlockPlan, stamp_ms: int, values: list[float], arrived_s: float) -> list[Sample]:
        """A block's packet (its 24-bit stamp and values in variable order): the samples it
        releases, in order."""
        t_ms = crtp.unwrap_ms(stamp_ms, self._reference_ms)
        self._reference_ms = t_ms if self._reference_ms is None else max(self._reference_ms, t_ms)
        fresh = self._fresh[plan.stream]
        fresh[plan.part] = (t_ms, list(values))
        if len(fresh) == self._parts[plan.stream]:
            t_row = max(t for t, _ in fresh.values())
            row = [v for part in sorted(fresh) for v in fresh[part][1]]
            fresh.clear()
            heapq.heappush(
                self._pending,
                Sample(t_row, STREAMS.index(plan.stream), self._seq, plan.stream, np.array(row), arrived_s),
            )
            self._seq += 1
        self._horizon_ms = t_ms if self._horizon_ms is None else max(self._horizon_ms, t_ms)
        t_ms_horizon = self._horizon_ms
        return self._release(lambda s: s.t_ms < t_ms_horizon)

    def flush(self) -> list[Sample]:
        """Every sample still held (nothing more will arrive), in order."""
        return self._release(lambda s: True)

    def _release(self, ready: Callable[[Sample], bool]) -> list[Sample]:
        out = []
        while self._pending and ready(self._pending[0]):
            sample = heapq.heappop(self._pending)
            key = (sample.t_ms, sample.rank)
            if self._released is not None and key < self._released:
                self.late += 1
                sample.late = True  # kept for the record, not localized
            else:
                self._released = key
            out.append(sample)
        return out
