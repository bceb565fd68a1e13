"""A calibration's file: TOML, ``firefly calibrate``'s output and ``--calibration``'s input.

::

    format = "firefly-vlp calibration 1"
    flights = ["t1", "t2", ...]          # what it was fitted on
    [[led]]                              # one per LED: gain, lambertian_order (diffuse_w,
    gain = 0.93                          # pattern_shape where the fit had them)
    lambertian_order = 7.1
    [[fit]]                              # optional: each LED's fit quality (calibrate.LedFit)
    ...
    [[model]]                            # optional: another channel model's fit on the same
    name = "pattern-diffuse"             # flights, for the methods whose estimator assumes it
    [[model.led]]                        # (Calibration.others, for_model): firefly calibrate
    gain = 1.02                          # writes the pattern + diffuse fit beside the
    lambertian_order = 14.3              # Lambertian one
    diffuse_w = 3.1e-07
    pattern_shape = 24.0
    [[model.fit]]
    ...

A calibration is written whole or not at all (:mod:`firefly_vlp.io.outputs`); a bad file is
refused with one line naming it and what is wrong.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from firefly_vlp.analysis.calibrate import Calibration, LedFit
from firefly_vlp.errors import InputError
from firefly_vlp.io.outputs import write_file
from firefly_vlp.io.tables import read_toml
from firefly_vlp.io.toml_write import dumps as toml_dumps

FORMAT = "firefly-vlp calibration 1"


def write_calibration(calibration: Calibration, path: str | Path, *, force: bool = False) -> Path:
    """Write ``calibration`` as TOML (whole or not at all; an existing file only with ``force``)."""
    table: dict[str, object] = {"format": FORMAT, "flights": list(calibration.flights)}
    table |= _fit_tables(calibration)
    if calibration.others:
        table["model"] = [{"name": other.model, **_fit_tables(other)} for other in calibration.others]
    return write_file(Path(path), toml_dumps(table), force=force)


def _fit_tables(calibration: Calibration) -> dict[str, object]:
    """One fit's ``led`` tables (and ``fit`` tables, where it has them)."""
    table: dict[str, object] = {
        "led": [
            {"gain": g, "lambertian_order": m}
            | ({"diffuse_w": d} if calibration.diffuse_w else {})
            | ({"pattern_shape": a} if calibration.pattern_shapes else {})
            for g, m, d, a in zip(
                calibration.gains,
                calibration.lambertian_orders,
                calibration.diffuse_w or [0.0] * len(calibration.gains),
                calibration.pattern_shapes or [0.0] * len(calibration.gains),
                strict=True,
            )
        ],
    }
    if calibration.fit:
        table["fit"] = [{k: v for k, v in dataclasses.asdict(f).items() if v == v} for f in calibration.fit]
    return table


def read_calibration(path: str | Path) -> Calibration:
    """Read a calibration written by :func:`write_calibration`."""
    path = Path(path)
    table = read_toml(path, missing=f"{path}: no such calibration file", format_name=FORMAT)
    unknown = sorted(set(table) - {"format", "flights", "led", "fit", "model"})
    if unknown:
        raise InputError(f"{path}: unknown key {unknown[0]!r}")
    flights = tuple(str(f) for f in table.get("flights", []))
    models = table.get("model", [])
    if not isinstance(models, list) or not all(isinstance(m, dict) for m in models):
        raise InputError(f"{path}: model must be [[model]] tables")
    others = []
    for k, model in enumerate(models):
        where = f"{path}: model {k + 1}"
        unknown = sorted(set(model) - {"name", "led", "fit"})
        if unknown:
            raise InputError(f"{where}: unknown key {unknown[0]!r}")
        other = _read_fits(where, model, flights, ())
        if model.get("name") != other.model:
            raise InputError(
                f"{where}: its [[model.led]] tables fit {other.model!r}, not {model.get('name')!r}"
            )
        others.append(other)
    return _read_fits(str(path), table, flights, tuple(others))


def _read_fits(
    where: str, table: dict, flights: tuple[str, ...], others: tuple[Calibration, ...]
) -> Calibration:
    """One fit from its ``led`` (and ``fit``) tables."""
    leds = table.get("led")
    if not isinstance(leds, list) or not all(isinstance(led, dict) for led in leds):
        raise InputError(f"{where}: needs [[led]] tables with gain and lambertian_order")
    with_diffuse = bool(leds) and "diffuse_w" in leds[0]
    with_shape = bool(leds) and "pattern_shape" in leds[0]
    keys = {"gain", "lambertian_order"} | ({"diffuse_w"} if with_diffuse else set())
    keys |= {"pattern_shape"} if with_shape else set()
    for k, led in enumerate(leds):
        if set(led) != keys:
            raise InputError(f"{where}: led {k + 1} must have exactly {', '.join(sorted(keys))}, as led 1")
        if not all(isinstance(v, int | float) and not isinstance(v, bool) for v in led.values()):
            raise InputError(f"{where}: led {k + 1}: {', '.join(sorted(keys))} must be numbers")
    return Calibration(
        gains=tuple(float(led["gain"]) for led in leds),
        lambertian_orders=tuple(float(led["lambertian_order"]) for led in leds),
        flights=flights,
        fit=_read_fit(where, table.get("fit", [])),
        diffuse_w=tuple(float(led["diffuse_w"]) for led in leds) if with_diffuse else (),
        pattern_shapes=tuple(float(led["pattern_shape"]) for led in leds) if with_shape else (),
        others=others,
    )


def _read_fit(where: str, entries: object) -> tuple[LedFit, ...]:
    """The optional ``[[fit]]`` tables of a calibration file (fit quality, one per LED)."""
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise InputError(f"{where}: fit must be [[fit]] tables")
    fields = {f.name: f.type for f in dataclasses.fields(LedFit)}
    out = []
    for k, entry in enumerate(entries):
        unknown = sorted(set(entry) - set(fields))
        if unknown:
            raise InputError(f"{where}: fit {k + 1}: unknown key {unknown[0]!r}")
        try:
            out.append(LedFit(**{"order_se": float("nan"), "warning": "", **entry}))
        except TypeError as exc:
            raise InputError(f"{where}: fit {k + 1}: {exc}") from None
    return tuple(out)
