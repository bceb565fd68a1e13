"""A sweep file: the base scenario, the methods, the parameters and how to sample them.

A sweep file is TOML; everything is checked here, before any work starts, and a mistake is one
line naming the file, the key and the problem (exit 2 from the CLI)::

    name = "spacing"                  # optional (default: the file's stem)
    scenario = "ceiling"              # a scenario preset or file (relative to this file)
    methods = ["firefly", "pso"]      # any of the registry's
    sampling = "grid"                 # "grid" (every combination) | "random" | "lhs"
    points = 40                       # random and lhs only: how many points to draw
    repeats = 3                       # each point flown with this many seeds (default 1)
    seed = 1                          # the sweep's seed: every point's seed derives from it

    [parameters]                      # name = [values] or, for random / lhs, {low, high}
    "layout.grid" = [2, 3, 4]         # LEDs per side of a square grid (or [nx, ny])
    "layout.spacing_m" = [0.8, 1.2]   # the grid's pitch (m), centred in the room
    "leds.pt_w" = {low = 0.5, high = 4.0, log = true}   # every LED's field
    "flights" = [1, 2]                # any scenario key, dotted into its tables:
    "receiver.noise.electronics_std_v" = [0.0, 0.0065]
    "testbed.leds" = [[{...}, {...}, {...}], ...]       # explicit layouts, as lists of LEDs

Parameters are paths into the scenario file's tables (see :mod:`firefly_vlp.simulate.scenario`), plus
two families of our own: ``layout.grid`` / ``layout.spacing_m`` / ``layout.z_m`` build a grid
of the base testbed's first LED, with the frequency IDs of
:func:`~firefly_vlp.receiver.frequency_plan` on the point's receiver (from the base LEDs'
lowest ID up); ``leds.FIELD`` sets a field of every LED.  Each parameter's every value is
applied alone to the base scenario and built, so an unknown field or a wrong type is refused
here; a combination that cannot be built (a grid wider than its room) fails its point, which
records the error, and the sweep goes on.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from firefly_vlp.errors import InputError
from firefly_vlp.io.tables import read_toml
from firefly_vlp.localize import METHODS
from firefly_vlp.simulate.scenario import SCENARIOS

SAMPLINGS = ("grid", "random", "lhs")
#: The parameter families of our own, besides the scenario's tables.
LAYOUT_KEYS = ("grid", "spacing_m", "z_m")
LED_KEYS = ("pt_w", "lambertian_order", "gain", "normal", "diffuse_w")
#: The scenario file's top-level keys a parameter may start with.
SCENARIO_KEYS = (
    "flights",
    "testbed",
    "true_testbed",
    "trajectory",
    "receiver",
    "quadrotor",
    "sensors",
    "noise",
)
_TOP_KEYS = ("name", "scenario", "methods", "sampling", "points", "repeats", "seed", "parameters")


@dataclass(frozen=True, kw_only=True)
class Parameter:
    """One swept parameter: a list of ``values``, or a range [``low``, ``high``] (random, lhs),
    log-uniform when ``log``, rounded to integers when ``integer``."""

    name: str
    values: tuple[Any, ...] = ()
    low: float | None = None
    high: float | None = None
    log: bool = False
    integer: bool = False

    def value_at(self, u: float) -> Any:
        """The value at quantile ``u`` in [0, 1): a list entry, or a point of the range."""
        if self.values:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        assert self.low is not None and self.high is not None
        if self.log:
            x = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        else:
            x = self.low + u * (self.high - self.low)
        return round(x) if self.integer else x


@dataclass(frozen=True, kw_only=True)
class Point:
    """One run of the sweep: its index, repeat, parameter values, id and seed."""

    index: int
    repeat: int
    values: dict[str, Any]
    point_id: str
    seed: int


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    """A parsed, checked sweep file (module docstring)."""

    name: str
    scenario: str
    #: What the points' ids take the base scenario to be: a preset's name, or a file's hash
    #: (an edited scenario file makes new points).
    scenario_digest: str
    folder: Path
    methods: tuple[str, ...]
    sampling: Literal["grid", "random", "lhs"]
    points: int | None
    repeats: int
    seed: int
    parameters: tuple[Parameter, ...]

    def combinations(self) -> list[dict[str, Any]]:
        """The parameter values of every point (before repeats): the grid, or the draws."""
        names = [p.name for p in self.parameters]
        if self.sampling == "grid":
            grids = np.meshgrid(*[np.arange(len(p.values)) for p in self.parameters], indexing="ij")
            order = np.stack([g.ravel() for g in grids], axis=-1)
            return [
                {n: p.values[int(k)] for n, p, k in zip(names, self.parameters, row, strict=True)}
                for row in order
            ]
        assert self.points is not None
        if self.sampling == "lhs":
            from scipy.stats import qmc

            u = qmc.LatinHypercube(d=len(self.parameters), seed=np.random.default_rng(self.seed)).random(
                self.points
            )
        else:
            u = np.random.default_rng(self.seed).random((self.points, len(self.parameters)))
        return [
            {p.name: p.value_at(float(q)) for p, q in zip(self.parameters, row, strict=True)} for row in u
        ]

    def all_points(self) -> list[Point]:
        """Every run: each combination × each repeat, with its id and its seed."""
        out = []
        for index, values in enumerate(self.combinations()):
            for repeat in range(self.repeats):
                key = canonical(
                    {
                        "scenario": self.scenario_digest,
                        "methods": self.methods,
                        "values": values,
                        "repeat": repeat,
                    }
                )
                digest = hashlib.sha256(key.encode()).hexdigest()
                # The seed: the sweep's and the point's own (its parameters and repeat), so that a
                # point run alone, or in a grid grown around it, gives the same row.
                seed = int(np.random.SeedSequence([self.seed, int(digest[:15], 16)]).generate_state(1)[0])
                out.append(Point(index=index, repeat=repeat, values=values, point_id=digest[:20], seed=seed))
        return out

    def fingerprint(self) -> str:
        """What identifies the sweep's points (for the output folder's manifest)."""
        return hashlib.sha256(
            canonical({"scenario": self.scenario_digest, "methods": self.methods}).encode()
        ).hexdigest()[:20]


def canonical(value: Any) -> str:
    """A stable text of a JSON-like value (sorted keys, no spaces)."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"), default=list)


def _fail(where: str, message: str) -> InputError:
    return InputError(f"{where}: {message}")


def _int(value: Any, where: str, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise _fail(where, f"expected an integer >= {low}, got {value!r}")
    return value


def _parameter(name: Any, value: Any, where: str, sampling: str) -> Parameter:
    if not isinstance(name, str) or not name:
        raise _fail(where, f"parameter names must be strings, got {name!r}")
    head, _, rest = name.partition(".")
    if head == "layout":
        if rest not in LAYOUT_KEYS:
            raise _fail(f"{where}.{name}", f"unknown layout field {rest!r} (known: {', '.join(LAYOUT_KEYS)})")
    elif head == "leds":
        if rest not in LED_KEYS:
            raise _fail(f"{where}.{name}", f"unknown LED field {rest!r} (known: {', '.join(LED_KEYS)})")
    elif head not in SCENARIO_KEYS or (head == "flights" and rest):
        known = ", ".join(("layout.*", "leds.*", *SCENARIO_KEYS))
        raise _fail(f"{where}.{name}", f"unknown parameter {head!r} (known: {known})")
    if isinstance(value, list):
        if not value:
            raise _fail(f"{where}.{name}", "empty list of values: the sweep would have no point")
        return Parameter(name=name, values=tuple(value))
    if isinstance(value, dict):
        if sampling == "grid":
            raise _fail(f"{where}.{name}", "a grid needs a list of values, not a range")
        unknown = sorted(set(value) - {"low", "high", "log", "integer"})
        if unknown:
            raise _fail(
                f"{where}.{name}", f"unknown range key {unknown[0]!r} (known: low, high, log, integer)"
            )
        low, high = value.get("low"), value.get("high")
        for key, bound in (("low", low), ("high", high)):
            if isinstance(bound, bool) or not isinstance(bound, int | float) or not math.isfinite(bound):
                raise _fail(f"{where}.{name}.{key}", f"expected a number, got {bound!r}")
        assert low is not None and high is not None
        if not low < high:
            raise _fail(f"{where}.{name}", f"low ({low}) must be below high ({high})")
        log, integer = value.get("log", False), value.get("integer", False)
        for key, flag in (("log", log), ("integer", integer)):
            if not isinstance(flag, bool):
                raise _fail(f"{where}.{name}.{key}", f"expected true or false, got {flag!r}")
        if log and low <= 0:
            raise _fail(f"{where}.{name}", "a log range needs low > 0")
        return Parameter(name=name, low=float(low), high=float(high), log=log, integer=integer)
    raise _fail(f"{where}.{name}", f"expected a list of values or a {{low, high}} range, got {value!r}")


def spec_from_table(table: dict[str, Any], where: str, folder: Path, default_name: str) -> SweepSpec:
    """The sweep a parsed TOML table describes; every field checked (module docstring)."""
    unknown = sorted(set(table) - set(_TOP_KEYS))
    if unknown:
        raise _fail(where, f"unknown key {unknown[0]!r} (known: {', '.join(sorted(_TOP_KEYS))})")
    name = table.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise _fail(f"{where}.name", f"expected a string, got {name!r}")
    scenario = table.get("scenario", "paper")
    if not isinstance(scenario, str) or not scenario:
        raise _fail(f"{where}.scenario", f"expected a preset name or a file, got {scenario!r}")
    if scenario in SCENARIOS:
        digest = scenario
    else:
        scenario_path = folder / scenario
        if not scenario_path.is_file():
            raise _fail(
                f"{where}.scenario", f"{scenario!r} is neither a preset ({', '.join(SCENARIOS)}) nor a file"
            )
        digest = hashlib.sha256(scenario_path.read_bytes()).hexdigest()
    methods = table.get("methods")
    if not isinstance(methods, list) or not methods or not all(isinstance(m, str) for m in methods):
        raise _fail(f"{where}.methods", f"expected a non-empty list of method names, got {methods!r}")
    for m in methods:
        if m not in METHODS:
            raise _fail(f"{where}.methods", f"unknown method {m!r} (known: {', '.join(METHODS)})")
    if len(set(methods)) != len(methods):
        raise _fail(f"{where}.methods", "a method is listed twice")
    sampling = table.get("sampling", "grid")
    if sampling not in SAMPLINGS:
        raise _fail(f"{where}.sampling", f"expected one of {', '.join(SAMPLINGS)}, got {sampling!r}")
    points = table.get("points")
    if sampling == "grid":
        if points is not None:
            raise _fail(f"{where}.points", "a grid has every combination; points is for random and lhs")
    else:
        points = _int(points, f"{where}.points", 1)
    repeats = _int(table.get("repeats", 1), f"{where}.repeats", 1)
    seed = _int(table.get("seed", 0), f"{where}.seed", 0)
    raw = table.get("parameters", {})
    if not isinstance(raw, dict):
        raise _fail(f"{where}.parameters", f"expected a table, got {raw!r}")
    parameters = tuple(_parameter(k, v, f"{where}.parameters", sampling) for k, v in raw.items())
    if not parameters:
        raise _fail(
            f"{where}.parameters", "no parameters: the sweep would be one point (use firefly evaluate)"
        )
    return SweepSpec(
        name=name,
        scenario=scenario,
        scenario_digest=digest,
        folder=folder,
        methods=tuple(methods),
        sampling=sampling,
        points=points,
        repeats=repeats,
        seed=seed,
        parameters=parameters,
    )


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and check a sweep file, then build every parameter value alone on the base scenario
    (:func:`~firefly_vlp.sweep.scenarios.check_values`), so that nothing starts on a bad file."""
    from firefly_vlp.sweep.scenarios import check_values

    path = Path(path)
    table = read_toml(path, missing=f"{path}: no such sweep file")
    spec = spec_from_table(table, str(path), path.parent, path.stem)
    check_values(spec, str(path))
    return spec


__all__ = ["Parameter", "Point", "SweepSpec", "canonical", "load_sweep", "spec_from_table"]
