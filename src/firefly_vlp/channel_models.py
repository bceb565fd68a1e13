"""The channel models an estimator can assume, and which one a localizer assumes.

A model is named by what a calibration fits for each LED beside its gain and Lambertian order
(:mod:`firefly_vlp.channel`): ``lambertian``, the paper's eq. 1 alone; ``diffuse``, with the
diffuse term D_i (eq. 1b); ``pattern``, with the pattern's shoulder a (``channel.led_pattern``);
``pattern-diffuse``, with both.  The default leave-one-flight-out calibration fits each method
the model its estimator assumes (:mod:`firefly_vlp.analysis.testbeds`).
"""

from __future__ import annotations

from firefly_vlp.errors import InputError

LAMBERTIAN, DIFFUSE, PATTERN, PATTERN_DIFFUSE = "lambertian", "diffuse", "pattern", "pattern-diffuse"
CHANNEL_MODELS = (LAMBERTIAN, DIFFUSE, PATTERN, PATTERN_DIFFUSE)


def channel_model(localizer: object) -> str:
    """The channel model ``localizer``'s estimator assumes (one of :data:`CHANNEL_MODELS`): the
    one the default leave-one-flight-out calibration fits for it.  A method says so by its class
    attribute ``channel_model`` (fusion and its smoother: ``pattern-diffuse``); one that does not
    say, a user's own, assumes the paper's Lambertian eq. 1, as the paper's methods do."""
    model = getattr(localizer, "channel_model", LAMBERTIAN)
    if model not in CHANNEL_MODELS:
        name = getattr(localizer, "name", type(localizer).__name__)
        raise InputError(f"method {name!r}: channel_model {model!r} is none of {', '.join(CHANNEL_MODELS)}")
    return str(model)
