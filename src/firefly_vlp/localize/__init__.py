"""Localizers: one call shape, one registry.

Every localizer is a frozen dataclass of its parameters with ``locate(log) -> Estimates``,
causal (an estimate at t uses only samples at or before t).  ``METHODS`` maps the names the
CLI, the evaluation and the benchmarks use to their default-parameter constructors:

* ``firefly`` — the paper's method: fused height, then 2D ML trilateration, level then tilted;
* ``indirect-h`` — Plets et al.'s height sweep (exhaustive 1 mm);
* ``indirect-h-fast`` — the same with the coarse-to-fine fast search;
* ``pso`` — the 3D particle-swarm baseline (Carreño et al. 2020), 200 particles × 20 iterations;
* ``fusion`` — our causal EKF over VLP, IMU and barometer (beyond the paper);
* ``fusion-smoother`` — fusion's filter with a Rauch–Tung–Striebel pass back over the flight:
  NOT causal (every estimate uses the whole flight), for analysing recorded flights only.

:func:`is_causal` tells which is which; only causal methods stream.  Each also says which
channel model its estimator assumes (:func:`~firefly_vlp.channel_models.channel_model`: the
paper's Lambertian, or fusion's and its smoother's pattern shoulder and diffuse term), the model
the default leave-one-flight-out calibration fits for it (:mod:`firefly_vlp.analysis.testbeds`).
Each localizer says how it streams (its ``streaming`` method, see
:mod:`~firefly_vlp.localize.streaming`), so adding a method is writing its module and one line
here.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

from firefly_vlp.channel_models import channel_model
from firefly_vlp.errors import InputError
from firefly_vlp.localize.base import Estimates, Localizer, is_causal
from firefly_vlp.localize.firefly import Firefly, FireflyParams
from firefly_vlp.localize.fusion import Fusion, FusionParams
from firefly_vlp.localize.height import HeightFilterParams
from firefly_vlp.localize.indirect_h import IndirectH, IndirectHParams, indirect_h_fix
from firefly_vlp.localize.pso import Pso, PsoParams, pso_fix
from firefly_vlp.localize.smoother import FusionSmoother
from firefly_vlp.localize.streaming import (
    EpochEstimate,
    StreamingLocalizer,
    locate_per_epoch,
    replay,
    streaming_localizer,
)
from firefly_vlp.localize.trilateration import linear_ls_2d, ml_2d

METHODS: dict[str, Callable[[], Localizer]] = {
    "firefly": Firefly,
    "indirect-h": IndirectH,
    "indirect-h-fast": lambda: IndirectH(params=IndirectHParams(coarse_step_m=0.01), name="indirect-h-fast"),
    "pso": Pso,
    "fusion": Fusion,
    "fusion-smoother": FusionSmoother,
}


def get_localizer(
    name: str, *, label: str | None = None, params: object | None = None, **settings: Any
) -> Localizer:
    """The localizer registered as ``name``, its parameters the defaults but for ``settings``.

    ``settings`` name fields of the method's parameter dataclass (``FireflyParams``,
    ``FusionParams``, …), e.g. ``get_localizer("firefly", tilt_correction=False)``; or give the
    whole parameter object as ``params``.  A configured localizer is labelled ``label``, or by
    default ``name`` with its settings (``firefly(tilt_correction=False)``), so two settings of
    one method can be scored side by side in one :func:`~firefly_vlp.analysis.evaluate.evaluate`.  A
    label may not be another registered method's name.
    """
    try:
        factory = METHODS[name]
    except (KeyError, TypeError):
        raise InputError(f"unknown method {name!r}; known methods: {', '.join(METHODS)}") from None
    if label is not None and label != name and label in METHODS:
        raise InputError(f"label {label!r} is another method's name; choose another")
    localizer = factory()
    current = getattr(localizer, "params", None)
    if params is not None and type(params) is not type(current):
        expected = type(current).__name__
        raise InputError(f"method {name!r} takes params of type {expected}, got {type(params).__name__}")
    base = current if params is None else params
    known = {f.name for f in dataclasses.fields(base)} if dataclasses.is_dataclass(base) else set()
    unknown = sorted(set(settings) - known)
    if unknown:
        raise InputError(
            f"method {name!r} has no parameter {', '.join(unknown)}; "
            f"its parameters: {', '.join(sorted(known)) or 'none'}"
        )
    chosen = dataclasses.replace(base, **settings) if settings else base  # type: ignore[type-var]
    if label is None and chosen != current:
        described = ", ".join(f"{k}={v!r}" for k, v in settings.items()) or "custom"
        label = f"{name}({described})"
    if chosen is not current:
        localizer = dataclasses.replace(localizer, params=chosen)  # type: ignore[type-var]
    if label is not None:
        localizer = dataclasses.replace(localizer, name=label)  # type: ignore[type-var]
    return localizer


__all__ = [
    "METHODS",
    "EpochEstimate",
    "Estimates",
    "Firefly",
    "FireflyParams",
    "Fusion",
    "FusionParams",
    "FusionSmoother",
    "HeightFilterParams",
    "IndirectH",
    "IndirectHParams",
    "Localizer",
    "Pso",
    "PsoParams",
    "StreamingLocalizer",
    "channel_model",
    "get_localizer",
    "indirect_h_fix",
    "is_causal",
    "linear_ls_2d",
    "locate_per_epoch",
    "ml_2d",
    "pso_fix",
    "replay",
    "streaming_localizer",
]
