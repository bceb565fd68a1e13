"""A sweep point's scenario: the base scenario's table with the point's values set.

A parameter is a path into the scenario file's tables (``receiver.noise.electronics_std_v``),
``leds.FIELD`` (that field of every LED) or ``layout.grid`` / ``layout.spacing_m`` /
``layout.z_m`` (a grid of the base testbed's first LED, centred in its room, at the IDs of a
frequency plan on the point's receiver chain; a direct-readings receiver has no FFT bins to keep
apart, and its LEDs take multiples of the lowest ID).  :func:`point_table` builds the point's table and
:func:`point_scenario` its :class:`~firefly_vlp.simulate.scenario.Scenario`, with every check of a
scenario file; :func:`check_values` builds each parameter's every value alone, before any work.
"""

from __future__ import annotations

import copy
import functools
import math
from pathlib import Path
from typing import Any

from firefly_vlp.errors import InputError
from firefly_vlp.io.tables import read_toml
from firefly_vlp.io.testbed_toml import testbed_to_table
from firefly_vlp.receiver import frequency_plan
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.scenario import SCENARIOS, Scenario, scenario_from_table
from firefly_vlp.simulate.simulator import Receiver
from firefly_vlp.sweep.spec import SweepSpec
from firefly_vlp.testbed import PRESETS, Testbed


def _base_table(spec: SweepSpec) -> tuple[dict[str, Any], str, Path]:
    """The base scenario as a scenario-file table, where it comes from, and its folder."""
    if spec.scenario in SCENARIOS:
        return {"preset": spec.scenario}, f"scenario {spec.scenario}", spec.folder
    path = spec.folder / spec.scenario
    return read_toml(path, missing=f"{path}: no such scenario file"), str(path), path.parent


def _base_scenario(spec: SweepSpec) -> Scenario:
    return _scenario_of(spec.scenario, spec.folder, spec.scenario_digest)


@functools.lru_cache(maxsize=8)
def _scenario_of(scenario: str, folder: Path, digest: str) -> Scenario:
    """The base scenario, built once per process (``digest`` keys an edited file apart)."""
    if scenario in SCENARIOS:
        return SCENARIOS[scenario]()
    path = folder / scenario
    return scenario_from_table(
        read_toml(path, missing=f"{path}: no such scenario file"), str(path), path.parent
    )


@functools.lru_cache(maxsize=32)
def _plan_frequencies(receiver: Receiver, n_leds: int, min_frequency_hz: float) -> tuple[float, ...]:
    """The frequency IDs of a layout of ``n_leds`` on ``receiver`` (one plan per worker and size):
    a receiver chain's frequency plan; for direct readings, which never see a frequency, distinct
    IDs k·``min_frequency_hz``."""
    if isinstance(receiver, DirectReadings):
        return tuple(min_frequency_hz * k for k in range(1, n_leds + 1))
    return frequency_plan(receiver, n_leds, min_frequency_hz=min_frequency_hz).frequencies_hz


def _testbed_reference(testbed: Testbed) -> dict[str, Any]:
    """A scenario-file testbed table for ``testbed``: its preset's name, else its parameters (the
    noise left to the receiver to measure, as a file stating none)."""
    if testbed.name in PRESETS and PRESETS[testbed.name]() == testbed:
        return {"preset": testbed.name}
    table = testbed_to_table(testbed)
    table.pop("noise")
    return table


def _grid_leds(
    testbed: Testbed, receiver: Receiver, layout: dict[str, Any], where: str
) -> list[dict[str, Any]]:
    """The LED tables of a grid layout (``layout.grid``, ``layout.spacing_m``, ``layout.z_m``)
    of the base testbed's first LED, centred in its room, at a frequency plan's IDs."""
    grid = layout.get("grid")
    if grid is None:
        n = round(math.sqrt(testbed.n_leds))
        grid = [n, n] if n * n == testbed.n_leds else None
        if grid is None:
            raise InputError(
                f"{where}: layout.spacing_m or z_m needs layout.grid (the base is no square grid)"
            )
    counts: list[Any] = [grid, grid] if not isinstance(grid, list) else list(grid)
    if len(counts) != 2:
        raise InputError(f"{where}: layout.grid must be a count or [nx, ny], got {grid!r}")
    nx, ny = counts
    for what, count in (("grid", nx), ("grid", ny)):
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise InputError(
                f"{where}: layout.{what} must be a count or [nx, ny] of counts >= 1, got {grid!r}"
            )
    if nx * ny < 3:
        raise InputError(f"{where}: layout.grid {grid!r} has {nx * ny} LEDs; at least three are needed")
    room = testbed.room_m
    spacing = layout.get("spacing_m", min(room[0] / nx, room[1] / ny))
    z = layout.get("z_m", float(testbed.led_positions_m[:, 2].mean()))
    for key, value in (("spacing_m", spacing), ("z_m", z)):
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise InputError(f"{where}: layout.{key} must be a number, got {value!r}")
    lowest = min(led.frequency_hz for led in testbed.leds)
    frequencies = _plan_frequencies(receiver, nx * ny, lowest)
    template = {
        k: v
        for k, v in testbed_to_table(testbed)["leds"][0].items()
        if k not in ("position_m", "frequency_hz")
    }
    leds: list[dict[str, Any]] = []
    for j in range(ny):
        for i in range(nx):
            x = room[0] / 2 + (i - (nx - 1) / 2) * spacing
            y = room[1] / 2 + (j - (ny - 1) / 2) * spacing
            leds.append({**template, "position_m": [x, y, float(z)], "frequency_hz": frequencies[len(leds)]})
    return leds


def _set_path(table: dict[str, Any], path: list[str], value: Any, where: str) -> None:
    """table[path[0]][path[1]]... = value, creating tables on the way."""
    node = table
    for key in path[:-1]:
        child = node.setdefault(key, {})
        if not isinstance(child, dict):
            raise InputError(f"{where}: {key!r} is not a table in the base scenario")
        node = child
    node[path[-1]] = copy.deepcopy(value)


def point_table(spec: SweepSpec, values: dict[str, Any], where: str) -> tuple[dict[str, Any], str, Path]:
    """The scenario-file table of a point: the base's with ``values`` set (module docstring)."""
    table, source, folder = _base_table(spec)
    table = copy.deepcopy(table)
    layout = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("layout.")}
    per_led = {k.partition(".")[2]: v for k, v in values.items() if k.startswith("leds.")}
    for name, value in values.items():
        if not name.startswith(("layout.", "leds.")):
            _set_path(table, name.split("."), value, where)
    if layout or per_led:
        base = _base_scenario(spec)
        if not isinstance(table.get("testbed"), dict):
            table["testbed"] = _testbed_reference(base.params.testbed)
        if layout:
            receiver = base.params.receiver
            if any(k.startswith("receiver.") for k in values):  # the point's own receiver
                receiver = scenario_from_table(
                    {**table, "testbed": table["testbed"]}, where, folder
                ).params.receiver
            table["testbed"]["leds"] = _grid_leds(base.params.testbed, receiver, layout, where)
        if per_led:
            leds = table["testbed"].get("leds") or testbed_to_table(base.params.testbed)["leds"]
            table["testbed"]["leds"] = [{**led, **copy.deepcopy(per_led)} for led in leds]
    return table, source, folder


def point_scenario(spec: SweepSpec, values: dict[str, Any], where: str) -> Scenario:
    """The scenario of a point (every check of :func:`~firefly_vlp.simulate.scenario.scenario_from_table`)."""
    table, source, folder = point_table(spec, values, where)
    return scenario_from_table(table, f"{where} (on {source})", folder)


def input_files(spec: SweepSpec) -> list[Path]:
    """The files a sweep reads besides its own file: the base scenario's file and trajectory file,
    and the trajectory files a parameter names (none of them may be an output)."""
    files = [] if spec.scenario in SCENARIOS else [spec.folder / spec.scenario]
    base = _base_scenario(spec)
    if base.trajectory_file is not None:
        files.append(Path(base.trajectory_file))
    _, _, folder = _base_table(spec)
    for parameter in spec.parameters:
        if parameter.name == "trajectory.file":
            files += [folder / value for value in parameter.values if isinstance(value, str)]
    return files


def check_values(spec: SweepSpec, where: str) -> None:
    """Build every parameter's every value alone on the base scenario: an InputError names the
    first that does not build (an unknown field, a wrong type), before any point runs."""
    _base_scenario(spec)
    for parameter in spec.parameters:
        for value in parameter.values or (parameter.low, parameter.high):
            if parameter.integer and isinstance(value, float):
                value = round(value)
            point_scenario(spec, {parameter.name: value}, f"{where}: parameter {parameter.name} = {value!r}")


__all__ = ["check_values", "input_files", "point_scenario", "point_table"]
