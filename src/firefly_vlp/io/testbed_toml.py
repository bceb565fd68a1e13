"""Testbed <-> plain TOML tables (for flight metadata and, later, scenario files).

A testbed table either names a preset (``preset = "firefly-logs"``) or spells it out whole;
with both, the explicit keys override the preset's.  Unknown keys are refused by name.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from firefly_vlp.errors import InputError
from firefly_vlp.io.tables import build_dataclass, build_dataclass_field
from firefly_vlp.optics import Led, Photodiode
from firefly_vlp.testbed import PER_LED_NOISE, Noise, Testbed, preset


def testbed_to_table(testbed: Testbed) -> dict[str, Any]:
    """A TOML-ready table holding every parameter of ``testbed``."""
    return {
        "name": testbed.name,
        "room_m": list(testbed.room_m),
        "photodiode": dataclasses.asdict(testbed.photodiode),
        "noise": dataclasses.asdict(testbed.noise),
        "leds": [
            {**dataclasses.asdict(led), "position_m": list(led.position_m), "normal": list(led.normal)}
            for led in testbed.leds
        ],
    }


def testbed_from_table(table: Any, where: str = "testbed") -> Testbed:
    """The testbed described by ``table`` (see the module docstring)."""
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table, got {type(table).__name__}")
    table = dict(table)
    base = preset(table.pop("preset")) if "preset" in table else None
    known = {"name", "room_m", "photodiode", "noise", "leds"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise InputError(f"{where}: unknown key {unknown[0]!r} (known: preset, {', '.join(sorted(known))})")
    if base is None and not {"photodiode", "leds"} <= set(table):
        raise InputError(f"{where}: needs a preset or both photodiode and leds")
    fields: dict[str, Any] = {}
    if "name" in table:
        fields["name"] = str(table["name"])
    if "room_m" in table:
        hint = tuple[float, float, float]
        fields["room_m"] = build_dataclass_field(hint, table["room_m"], f"{where}.room_m")
    if "photodiode" in table:
        fields["photodiode"] = build_dataclass(
            Photodiode, table["photodiode"], f"{where}.photodiode", base.photodiode if base else None
        )
    if "noise" in table:
        fields["noise"] = build_dataclass(
            Noise, table["noise"], f"{where}.noise", base.noise if base else None
        )
    if "leds" in table:
        if not isinstance(table["leds"], list):
            raise InputError(f"{where}.leds: expected a list of tables")
        fields["leds"] = tuple(
            build_dataclass(Led, led, f"{where}.leds[{i}]") for i, led in enumerate(table["leds"])
        )
        noise_table = table.get("noise", {})
        stated = set(noise_table) if isinstance(noise_table, dict) else set()
        # The preset's crosstalk table and ceilings describe the preset's LEDs, not these.
        dropped = {name: () for name in PER_LED_NOISE if name not in stated}
        if base is not None and dropped:
            fields["noise"] = dataclasses.replace(fields.get("noise", base.noise), **dropped)
    try:
        if base is not None:
            return dataclasses.replace(base, **fields)
        return Testbed(name=fields.pop("name", "custom"), **fields)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: {exc}") from None
