"""What a live run received, how it ended, and the lines and exit status it says it with.

A run (:func:`~firefly_vlp.live.client.run_live`) ends when the flight is over (no log data for
``idle_stop_s``), after ``duration_s``, on Ctrl-C, or when the link is lost; :class:`LiveResult`
holds what it received and wrote, :func:`status_line` is the line shown while it runs,
:func:`outcome_line` the one it ends with, :data:`EXIT_STATUS` the exit status of each ending.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from firefly_vlp.io.mapping import Source
from firefly_vlp.live.variables import (
    STREAMS,
)
from firefly_vlp.localize import EpochEstimate

#: How a live run ended.
IDLE, DURATION, INTERRUPTED, LINK_LOST = "flight over", "duration reached", "interrupted", "link lost"


class LinkError(Exception):
    """The Crazyflie could not be reached (no answer, or the link driver refused the URI)."""


@dataclass
class LiveResult:
    """What a live run received and wrote."""

    reason: str = IDLE
    detail: str = ""
    #: Whether the estimates file was opened (the link came up and the TOC had the variables).
    wrote_estimates: bool = False
    samples: dict[str, int] = field(default_factory=lambda: dict.fromkeys(STREAMS, 0))
    estimates: int = 0
    good_fixes: int = 0
    extpos_sent: int = 0
    late: int = 0
    first_t_s: float = math.nan
    last_t_s: float = math.nan
    #: Per power epoch: wall time of the push into the localizer until its fix (s), and from
    #: the packet's arrival until the fix was written (s).
    push_to_fix_s: list[float] = field(default_factory=list)
    arrival_to_fix_s: list[float] = field(default_factory=list)
    #: Everything received (with ``keep_received``), per stream: full-clock ms, logged values.
    #: The log mapping's source logged for each stream.
    sources: dict[str, Source] = field(default_factory=dict)
    received: dict[str, list[tuple[int, np.ndarray]]] = field(
        default_factory=lambda: {s: [] for s in STREAMS}
    )


def status_line(result: LiveResult, rate_hz: float, last: EpochEstimate | None) -> str:
    """The live status line: time, epoch rate, LEDs in view and the last fix."""
    if last is None:
        return f"live: {sum(result.samples.values())} samples, no power epoch yet"
    p = last.position_m
    where = "no fix" if not np.all(np.isfinite(p)) else f"({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m"
    return (
        f"live: t {last.t_s:.2f} s, {rate_hz:.1f} epochs/s, {last.n_leds} LEDs in view, "
        f"last fix {last.status} {where}, {result.estimates} estimates"
    )


#: Exit status of ``firefly live`` per ending (2, bad input, comes from InputError).
EXIT_STATUS = {IDLE: 0, DURATION: 0, LINK_LOST: 4, INTERRUPTED: 130}

#: Exit status when the Crazyflie cannot be reached at all.
EXIT_NO_LINK = 3


def outcome_line(result: LiveResult, uri: str, method: str, written: list[str]) -> str:
    """The one line a live run ends with: why it ended, what it received and wrote."""
    counts = ", ".join(f"{s} {n}" for s, n in result.samples.items() if n)
    span = "" if math.isnan(result.first_t_s) else f" over t_s {result.first_t_s:.3f}-{result.last_t_s:.3f}"
    why = result.reason + (f" ({result.detail})" if result.detail else "")
    extra = f", {result.extpos_sent} external positions sent" if result.extpos_sent else ""
    late = f", {result.late} late samples not localized" if result.late else ""
    return (
        f"{why} on {uri}: {result.estimates} estimates by {method} ({result.good_fixes} ok){extra} "
        f"from {sum(result.samples.values())} samples ({counts or 'none'}){span}{late}; "
        f"wrote {', '.join(written) or 'nothing'}"
    )
