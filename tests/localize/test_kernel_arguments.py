"""A kernel is compiled once for every caller's arrays: read-only (a frozen log's) and writable
inputs reach it as the same type (compiled/arguments.read_only)."""

from __future__ import annotations

import dataclasses

import numpy as np

from firefly_vlp.localize import get_localizer
from firefly_vlp.localize.compiled.arguments import read_only
from firefly_vlp.log import FlightLog, Stream


def _frozen(log: FlightLog) -> FlightLog:
    streams = {}
    for field in dataclasses.fields(log):
        stream = getattr(log, field.name)
        if isinstance(stream, Stream):
            t, values = stream.t_s.copy(), stream.values.copy()
            t.flags.writeable = values.flags.writeable = False
            streams[field.name] = Stream(t, values)
    return dataclasses.replace(log, **streams)


def test_read_only_is_a_view_that_only_reads() -> None:
    values = np.arange(6.0)
    view = read_only(values)
    assert not view.flags.writeable and np.shares_memory(view, values) and values.flags.writeable
    assert read_only(view) is view and read_only([1, 2], np.int64).dtype == np.int64


def test_the_height_filter_compiles_once_for_frozen_and_writable_logs(synthetic_log: FlightLog) -> None:
    from firefly_vlp.localize.compiled import height

    firefly = get_localizer("firefly")
    writable = firefly.locate(synthetic_log)
    frozen = firefly.locate(_frozen(synthetic_log))
    np.testing.assert_array_equal(writable.position_m, frozen.position_m)
    assert len(height.take_table.signatures) == 1, height.take_table.signatures
