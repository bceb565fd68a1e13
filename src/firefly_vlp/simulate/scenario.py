"""Scenarios: a testbed, its noise, the sensors, the trajectories and a seed, as TOML or a preset.

Presets:

* ``paper`` — the paper's simulation table (Pt 4.7 W, m = 14, 5.2 mm², 160° field of view, the
  four LEDs at 60/120/240/480 Hz) flown over a campaign of eight test flights (heights 0.2-1.8 m,
  curves and direction changes), read through the firmware-like receiver chain;
* ``firefly-logs`` — the testbed as the real logs were flown: the logs' testbed (Pt 1.35 W, π/4
  convention) as the estimators believe it, LEDs that really radiate with the gains and orders
  ``firefly calibrate`` fits on the real flights, the paper's route, and the logs' sensor
  clocks (jitter, lost samples);
* ``ceiling`` — a 4 × 4 × 3 m room with a 3 × 3 grid of ceiling luminaires facing down and a
  photodiode facing up (:meth:`~firefly_vlp.testbed.Testbed.ceiling`), read at nine frequency
  IDs by a 4 kHz receiver (:func:`ceiling_receiver`), flown over the campaign's eight flights.

A scenario file is TOML; every table is optional and starts from the preset named by
``preset`` (default ``paper``)::

    preset = "paper"
    name = "my-room"
    seed = 7
    flights = 8

    [testbed]                 # as in flight.toml: preset = "...", or leds/photodiode/noise/room_m
    preset = "paper"
    [true_testbed]            # optional: how the LEDs really radiate
    [trajectory]
    kind = "campaign"         # "campaign" | "paper-route" | "waypoints" | "crazyflie"
    file = "path.csv"         # for waypoints / crazyflie (relative to the scenario file)
    [receiver]                # preset = firmware|coherent|ideal|ceiling: a receiver chain
                              # (firefly_vlp.receiver.ChainParams fields), or preset =
                              # "direct-readings": the channel read at the true pose
                              # (firefly_vlp.simulate.DirectReadings: rate_hz, offset_s, log_std)
    [quadrotor]               # firefly_vlp.flight.Quadrotor fields; preset = default|ideal
    [sensors]                 # firefly_vlp.flight.SensorSuite fields; preset = default|noiseless|firefly-logs
    [noise]
    enabled = false           # every noise and disturbance off at once

Unknown keys, wrong types and keys with other units are refused with one line naming the key;
a testbed with an LED outside its room, or a trajectory leaving it, likewise.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from firefly_vlp.analysis.calibrate import Calibration
from firefly_vlp.errors import InputError
from firefly_vlp.flight import (
    PaperRoute,
    Quadrotor,
    SensorSuite,
    campaign_flights,
    check_inside_room,
    read_crazyflie_csv,
    read_waypoints,
)
from firefly_vlp.flight.trajectory import Trajectory
from firefly_vlp.io.outputs import safe_name
from firefly_vlp.io.tables import build_dataclass, read_toml
from firefly_vlp.io.testbed_toml import testbed_from_table
from firefly_vlp.limits import MAX_FLIGHTS, check_count, check_memory, check_seed
from firefly_vlp.log import FlightLog
from firefly_vlp.receiver import ChainParams, SamplingSchedule, dark_floor_w, saturation_reading_w
from firefly_vlp.receiver import crosstalk as receiver_crosstalk
from firefly_vlp.simulate.direct_readings import DirectReadings
from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight, simulation_bytes
from firefly_vlp.testbed import Noise, Testbed

TRAJECTORY_KINDS = ("campaign", "paper-route", "waypoints", "crazyflie")

#: The real LEDs: the Lambertian orders `firefly calibrate` fits on the real flights t2-t8, and
#: gains set so that the simulated firmware chain's readings above 1 m have those flights'
#: per-LED medians (0.55, 0.79, 0.82, 0.51 µW): the fitted gains (0.65, 0.70, 0.67, 0.45)
#: times 0.67, 0.69, 0.74, 0.63, the ratio of real to simulated medians with the fitted gains
#: divided by the chain's own read-out factors (0.960, 0.841, 0.800, 0.880).
_REAL_LEDS = Calibration(
    gains=(0.453, 0.576, 0.621, 0.322),
    lambertian_orders=(7.2, 7.3, 7.7, 6.5),
    flights=("logcurve_t2..t8",),
)


#: White electronic noise at the ADC (V rms per sample) that gives the simulated readings on the
#: pad, with no LED in view, the real logs' floor (mean 0.04-0.06 µW by LED on flights t2-t8).
DECK_ELECTRONICS_STD_V = 6.5e-3


def _firmware_10hz() -> ChainParams:
    """The firmware chain with the pause that gives the logs' 10 Hz reading rate, and the deck's
    measured noise floor."""
    chain = ChainParams.firmware()
    return dataclasses.replace(
        chain,
        sampling=dataclasses.replace(chain.sampling, pause_s=0.036),
        noise=dataclasses.replace(chain.noise, electronics_std_v=DECK_ELECTRONICS_STD_V),
    )


def ceiling_receiver() -> ChainParams:
    """The ceiling room's receiver: the Firefly deck's amplifier and electronics noise, sampled at
    4 kHz in 200-sample windows (20 Hz bins, 50 ms) with 50 ms pauses (10 readings a second),
    each LED read at its own bin: nine frequency IDs on bins from 200 Hz
    (:func:`~firefly_vlp.receiver.frequency_plan`), clear of 100 Hz flicker."""
    chain = ChainParams.coherent()
    return dataclasses.replace(
        chain,
        sampling=SamplingSchedule(sample_rate_hz=4000.0, samples_per_window=200, pause_s=0.05),
        noise=dataclasses.replace(chain.noise, electronics_std_v=DECK_ELECTRONICS_STD_V),
    )


#: The believed noise fields a receiver chain measures, and how (see :func:`with_receiver_noise`).
RECEIVER_NOISE: dict[str, Callable[[ChainParams, Testbed], Any]] = {
    "floor_w": dark_floor_w,
    "crosstalk": receiver_crosstalk,
    "saturation_w": saturation_reading_w,
}


def with_receiver_noise(params: SimulationParams, fields: Collection[str]) -> SimulationParams:
    """``params`` whose believed testbed has the named noise fields of its receiver chain.

    Each is measured as a user would measure it: the floor on the pad
    (:func:`~firefly_vlp.receiver.dark_floor_w`), the crosstalk and the ceilings with one LED
    lit at a time (:func:`~firefly_vlp.receiver.crosstalk`,
    :func:`~firefly_vlp.receiver.saturation_reading_w`).  The paper's table gives none of them,
    and a testbed without a floor makes the estimators read the pad's noise (about 0.04 µW
    through the deck's electronics) as light.  A :class:`DirectReadings` receiver reads the
    channel alone: no floor, no crosstalk, no ceilings (:class:`~firefly_vlp.testbed.Noise`'s
    defaults).
    """
    if not fields:
        return params
    _check_receiver_noise(fields, "with_receiver_noise")
    testbed, receiver = params.testbed, params.receiver
    if isinstance(receiver, DirectReadings):
        measured = {name: getattr(Noise(), name) for name in fields}
    else:  # each measured once per receiver and set of frequency IDs (characterise.receiver_view)
        measured = {name: RECEIVER_NOISE[name](receiver, testbed) for name in fields}
    noise = dataclasses.replace(testbed.noise, **measured)
    return dataclasses.replace(params, testbed=dataclasses.replace(testbed, noise=noise))


def _check_receiver_noise(fields: Collection[str], where: str) -> None:
    """An InputError unless every name in ``fields`` is a key of :data:`RECEIVER_NOISE`."""
    unknown = sorted(set(fields) - set(RECEIVER_NOISE))
    if unknown:
        raise InputError(f"{where}: noise field {unknown[0]!r} is not one of {', '.join(RECEIVER_NOISE)}")


def unstated_noise(noise: Noise, stated: Collection[str]) -> tuple[str, ...]:
    """The receiver-measured noise fields that ``noise`` leaves at Noise's default and a file did
    not state: those a scenario derives from its receiver."""
    default = Noise()
    return tuple(
        name
        for name in RECEIVER_NOISE
        if name not in stated and getattr(noise, name) == getattr(default, name)
    )


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A named simulation setup: parameters, trajectories, how many flights, the seed."""

    name: str
    params: SimulationParams
    trajectory: str = "campaign"
    trajectory_file: Path | None = None
    flights: int = 8
    seed: int = 0
    #: The believed testbed's noise fields derived from the receiver chain
    #: (:func:`with_receiver_noise`), so that a scenario file changing the receiver derives them
    #: again.  A record, not a switch: a Scenario never changes its own params.
    noise_from_receiver: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.trajectory not in TRAJECTORY_KINDS:
            raise InputError(
                f"scenario {self.name}: trajectory.kind {self.trajectory!r} is not one of "
                f"{', '.join(TRAJECTORY_KINDS)}"
            )
        if self.trajectory in ("waypoints", "crazyflie") and self.trajectory_file is None:
            raise InputError(
                f"scenario {self.name}: trajectory.kind {self.trajectory!r} needs trajectory.file"
            )
        safe_name(self.name, "scenario name")
        flights = check_count(f"scenario {self.name}: flights", self.flights, MAX_FLIGHTS)
        object.__setattr__(self, "flights", flights)
        object.__setattr__(self, "seed", check_seed(f"scenario {self.name}: seed", self.seed))
        _check_receiver_noise(self.noise_from_receiver, f"scenario {self.name}: noise_from_receiver")

    @classmethod
    def paper(cls) -> Scenario:
        """The paper's table, which gives no noise floor, crosstalk or ceilings: its receiver's."""
        params = SimulationParams(testbed=Testbed.paper(), receiver=_firmware_10hz())
        derived = tuple(RECEIVER_NOISE)
        return cls(name="paper", params=with_receiver_noise(params, derived), noise_from_receiver=derived)

    @classmethod
    def firefly_logs(cls) -> Scenario:
        testbed = Testbed.firefly_logs()
        params = SimulationParams(
            testbed=testbed,
            true_testbed=_REAL_LEDS.apply(testbed),
            receiver=_firmware_10hz(),
            sensors=SensorSuite.firefly_logs(),
        )
        # The testbed states all three: the floor measured on the real pad, the firmware's
        # crosstalk and ceilings.
        return cls(name="firefly-logs", params=params, trajectory="paper-route")

    @classmethod
    def ceiling(cls) -> Scenario:
        """The ceiling room (:meth:`Testbed.ceiling`, 3 × 3 luminaires over 4 × 4 × 3 m, photodiode
        facing up) on its receiver (:func:`ceiling_receiver`), which gives the floor, crosstalk
        and ceilings; the campaign's eight flights, over the room's middle half, 0.2-1.8 m high."""
        params = SimulationParams(testbed=Testbed.ceiling(), receiver=ceiling_receiver())
        derived = tuple(RECEIVER_NOISE)
        return cls(name="ceiling", params=with_receiver_noise(params, derived), noise_from_receiver=derived)

    def trajectories(self, seed: int) -> list[Trajectory]:
        """The scenario's ``flights`` trajectories (the campaign's depend on ``seed``)."""
        testbed = self.params.testbed
        if self.trajectory == "campaign":
            flights: list[Trajectory] = list(campaign_flights(seed, n_flights=self.flights, testbed=testbed))
        elif self.trajectory == "paper-route":
            flights = [PaperRoute()] * self.flights
        elif self.trajectory == "waypoints":
            assert self.trajectory_file is not None
            flights = [read_waypoints(self.trajectory_file)] * self.flights
        else:
            assert self.trajectory_file is not None
            flights = [read_crazyflie_csv(self.trajectory_file)] * self.flights
        durations = [trajectory.end_s - trajectory.start_s for trajectory in flights]
        check_memory(
            f"scenario {self.name}: {len(flights)} flight(s) of {sum(durations):.4g} s in all",
            simulation_bytes(self.params, durations),
        )
        for trajectory in flights[:1] if self.trajectory != "campaign" else flights:
            try:
                check_inside_room(trajectory, testbed, step_s=0.01)
            except InputError as exc:
                raise InputError(f"scenario {self.name}: trajectory: {exc}") from None
        return flights

    def simulate(self, *, flights: int | None = None, seed: int | None = None) -> list[FlightLog]:
        """Simulate the campaign: one FlightLog per flight, deterministic in ``seed``."""
        seed = self.seed if seed is None else check_seed(f"scenario {self.name}: seed", seed)
        scenario = dataclasses.replace(self, flights=flights) if flights is not None else self
        trajectories = scenario.trajectories(seed)
        rngs = np.random.default_rng(seed).spawn(len(trajectories))
        return [
            simulate_flight(self.params, trajectory, rng, name=f"{self.name}-{k + 1}")
            for k, (trajectory, rng) in enumerate(zip(trajectories, rngs, strict=True))
        ]


SCENARIOS = {"paper": Scenario.paper, "firefly-logs": Scenario.firefly_logs, "ceiling": Scenario.ceiling}

#: A scenario file's receiver presets (``[receiver] preset = ...``): four receiver chains and
#: the direct readings.
RECEIVERS: dict[str, Callable[[], Any]] = {
    "firmware": _firmware_10hz,
    "coherent": ChainParams.coherent,
    "ideal": ChainParams.ideal,
    "ceiling": ceiling_receiver,
    "direct-readings": DirectReadings,
}


def _preset_of(table: dict[str, Any], where: str, presets: dict[str, Any], default: str) -> Any:
    name = table.pop("preset", default)
    if name not in presets:
        raise InputError(f"{where}.preset: {name!r} is not one of {', '.join(presets)}")
    return presets[name]()


def scenario_from_table(table: dict[str, Any], where: str, folder: Path) -> Scenario:
    """The scenario a parsed TOML table describes (see the module docstring)."""
    table = dict(table)
    base = _preset_of(table, where, SCENARIOS, "paper")
    known = {"name", "seed", "flights", "testbed", "true_testbed", "trajectory", "receiver"}
    known |= {"quadrotor", "sensors", "noise"}
    unknown = sorted(set(table) - known)
    if unknown:
        raise InputError(f"{where}: unknown key {unknown[0]!r} (known: preset, {', '.join(sorted(known))})")
    params = base.params
    if "testbed" in table:
        params = dataclasses.replace(params, testbed=testbed_from_table(table["testbed"], f"{where}.testbed"))
    if "true_testbed" in table:
        true = testbed_from_table(table["true_testbed"], f"{where}.true_testbed")
        params = dataclasses.replace(params, true_testbed=true)
    for key, presets in (
        ("receiver", RECEIVERS),
        ("quadrotor", {"default": Quadrotor, "ideal": Quadrotor.ideal}),
        (
            "sensors",
            {
                "default": SensorSuite,
                "noiseless": SensorSuite.noiseless,
                "firefly-logs": SensorSuite.firefly_logs,
            },
        ),
    ):
        if key in table:
            sub = dict(_table(table[key], f"{where}.{key}"))
            start = (
                _preset_of(sub, f"{where}.{key}", presets, "") if "preset" in sub else getattr(params, key)
            )
            # The preset's (else the base's) type: a receiver's fields are its kind's.
            built = build_dataclass(type(start), sub, f"{where}.{key}", start)
            params = dataclasses.replace(params, **{key: built})
    if "noise" in table:
        noise = dict(_table(table["noise"], f"{where}.noise"))
        enabled = noise.pop("enabled", True)
        if noise:
            raise InputError(f"{where}.noise: unknown key {sorted(noise)[0]!r} (known: enabled)")
        if not isinstance(enabled, bool):
            raise InputError(f"{where}.noise.enabled: expected true or false, got {enabled!r}")
        if not enabled:
            params = params.noiseless()
    kind, file = base.trajectory, base.trajectory_file
    if "trajectory" in table:
        traj = dict(_table(table["trajectory"], f"{where}.trajectory"))
        unknown = sorted(set(traj) - {"kind", "file"})
        if unknown:
            raise InputError(f"{where}.trajectory: unknown key {unknown[0]!r} (known: file, kind)")
        kind = traj.get("kind", kind)
        if not isinstance(kind, str):
            raise InputError(f"{where}.trajectory.kind: expected a string, got {kind!r}")
        if "file" in traj:
            if not isinstance(traj["file"], str):
                raise InputError(f"{where}.trajectory.file: expected a path, got {traj['file']!r}")
            file = folder / traj["file"]
    # The believed noise: a field the file's testbed states stays.  A receiver of the file's own
    # has its own floor, crosstalk and ceilings: every other field is measured on it.  With the
    # base's receiver, a field no testbed states (a zero floor, no crosstalk, no ceilings) is
    # derived from it, and so is one the base derived.
    noise_table = table["testbed"].get("noise", {}) if "testbed" in table else {}
    stated = set(noise_table) if isinstance(noise_table, dict) else set()
    own_receiver = params.receiver != base.params.receiver
    if own_receiver:
        derived = tuple(name for name in RECEIVER_NOISE if name not in stated)
    elif "testbed" in table:
        derived = unstated_noise(params.testbed.noise, stated)
    else:
        derived = base.noise_from_receiver
    if "testbed" in table or own_receiver:  # else the base's still hold
        try:
            params = with_receiver_noise(params, derived)
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    name = table.get("name", base.name)
    seed = table.get("seed", base.seed)
    flights = table.get("flights", base.flights)
    for key, value, kind_ in (("name", name, str), ("seed", seed, int), ("flights", flights, int)):
        if isinstance(value, bool) or not isinstance(value, kind_):
            raise InputError(f"{where}.{key}: expected a {kind_.__name__}, got {value!r}")
    safe_name(name, f"{where}.name")
    check_seed(f"{where}.seed", seed)
    check_count(f"{where}.flights", flights, MAX_FLIGHTS)
    return Scenario(
        name=name,
        params=params,
        trajectory=kind,
        trajectory_file=file,
        flights=flights,
        seed=seed,
        noise_from_receiver=derived,
    )


def _table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise InputError(f"{where}: expected a table, got {value!r}")
    return value


def load_scenario(name_or_path: str) -> Scenario:
    """A preset by name, or a scenario TOML file."""
    if name_or_path in SCENARIOS:
        return SCENARIOS[name_or_path]()
    path = Path(name_or_path)
    missing = f"{name_or_path}: no such scenario file, nor a preset ({', '.join(SCENARIOS)})"
    table = read_toml(path, missing=missing)
    return scenario_from_table(table, str(path), path.parent)


__all__ = ["RECEIVERS", "SCENARIOS", "Scenario", "ceiling_receiver", "load_scenario", "scenario_from_table"]
