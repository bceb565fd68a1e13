"""firefly-vlp: drone localization with visible light, after the Firefly paper.

The package in data-flow order::

    testbed.py   LEDs, photodiode, noise; presets Testbed.paper() and Testbed.firefly_logs()
    channel.py   the one forward model Pr(position, attitude), its gradient, its inversions
    receiver/    square waves, photodiode, ADC, FFT readings (the simulated signal chain)
    flight/      trajectories, quadrotor attitude, IMU and barometer models
    simulate/    simulator (full chain or direct readings), onto (a real flight), scenario, faults
    log.py       FlightLog: multi-rate streams of one flight, real or simulated
    io/          Firefly .mat logs, the canonical flight folder, Crazyflie logs, the estimates file
    localize/    firefly, indirect-h (+ fast), pso, fusion behind one registry, METHODS
    analysis/    evaluate, calibrate, crlb, ambiguity: what is made of estimates and flights
    report/      figures, tables and the HTML report;  cli/: the ``firefly`` command

Quick start::

    from firefly_vlp import load_flight, get_localizer, evaluate
    log = load_flight("logcurve_t1.mat")
    estimates = get_localizer("firefly").locate(log)
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from firefly_vlp.analysis.calibrate import Calibration, fit_calibration
    from firefly_vlp.analysis.calibration_file import read_calibration, write_calibration
    from firefly_vlp.analysis.evaluate import CampaignResult, evaluate, score
    from firefly_vlp.channel import (
        parallel_distance,
        received_power,
        received_power_gradient,
        rotation_matrix,
        tilted_distance,
    )
    from firefly_vlp.errors import InputError
    from firefly_vlp.io import load_flight, read_estimates, read_flight, write_estimates, write_flight
    from firefly_vlp.localize import METHODS, Estimates, get_localizer
    from firefly_vlp.log import DataWarning, FlightLog, Stream
    from firefly_vlp.optics import Led, Photodiode
    from firefly_vlp.simulate.direct_readings import DirectReadings
    from firefly_vlp.simulate.scenario import Scenario, load_scenario
    from firefly_vlp.simulate.simulator import SimulationParams, simulate_flight
    from firefly_vlp.testbed import Noise, Testbed

__version__ = "0.1.0"

#: Each public name's module: imported on first use (PEP 562), so that ``import firefly_vlp`` (and
#: ``firefly --version``) does not pay for scipy and pandas, which only some commands need.
_HOME = {
    "Calibration": "firefly_vlp.analysis.calibrate",
    "fit_calibration": "firefly_vlp.analysis.calibrate",
    "read_calibration": "firefly_vlp.analysis.calibration_file",
    "write_calibration": "firefly_vlp.analysis.calibration_file",
    "parallel_distance": "firefly_vlp.channel",
    "received_power": "firefly_vlp.channel",
    "received_power_gradient": "firefly_vlp.channel",
    "rotation_matrix": "firefly_vlp.channel",
    "tilted_distance": "firefly_vlp.channel",
    "InputError": "firefly_vlp.errors",
    "CampaignResult": "firefly_vlp.analysis.evaluate",
    "evaluate": "firefly_vlp.analysis.evaluate",
    "score": "firefly_vlp.analysis.evaluate",
    "load_flight": "firefly_vlp.io",
    "read_estimates": "firefly_vlp.io",
    "read_flight": "firefly_vlp.io",
    "write_estimates": "firefly_vlp.io",
    "write_flight": "firefly_vlp.io",
    "METHODS": "firefly_vlp.localize",
    "Estimates": "firefly_vlp.localize",
    "get_localizer": "firefly_vlp.localize",
    "DataWarning": "firefly_vlp.log",
    "FlightLog": "firefly_vlp.log",
    "Stream": "firefly_vlp.log",
    "Scenario": "firefly_vlp.simulate.scenario",
    "load_scenario": "firefly_vlp.simulate.scenario",
    "DirectReadings": "firefly_vlp.simulate.direct_readings",
    "SimulationParams": "firefly_vlp.simulate.simulator",
    "simulate_flight": "firefly_vlp.simulate.simulator",
    "Led": "firefly_vlp.optics",
    "Noise": "firefly_vlp.testbed",
    "Photodiode": "firefly_vlp.optics",
    "Testbed": "firefly_vlp.testbed",
}


def __getattr__(name: str) -> Any:
    if name not in _HOME:
        raise AttributeError(f"module 'firefly_vlp' has no attribute {name!r}")
    value = getattr(importlib.import_module(_HOME[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOME])


__all__ = [
    "METHODS",
    "Calibration",
    "CampaignResult",
    "DataWarning",
    "DirectReadings",
    "Estimates",
    "FlightLog",
    "InputError",
    "Led",
    "Noise",
    "Photodiode",
    "Scenario",
    "SimulationParams",
    "Stream",
    "Testbed",
    "evaluate",
    "fit_calibration",
    "get_localizer",
    "load_flight",
    "load_scenario",
    "parallel_distance",
    "read_calibration",
    "read_estimates",
    "read_flight",
    "received_power",
    "received_power_gradient",
    "rotation_matrix",
    "score",
    "simulate_flight",
    "tilted_distance",
    "write_calibration",
    "write_estimates",
    "write_flight",
]
