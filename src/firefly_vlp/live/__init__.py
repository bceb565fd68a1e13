"""Live on a Crazyflie: cflib streaming in, positions out; and an emulated Crazyflie to test on.

* :func:`~firefly_vlp.live.client.run_live` (``firefly live``): connect with Bitcraze's cflib
  (the ``crazyflie`` extra), log the deck's variables in blocks, push every sample into a
  method's streaming localizer, write each estimate as it is made, optionally send good fixes
  back as external positions and record everything received as a flight folder;
* :class:`~firefly_vlp.live.emulator.Emulator` (``firefly emulate``): a recorded or simulated
  flight served over cflib's UDP link, speaking CRTP as the firmware does;
* :mod:`~firefly_vlp.live.crtp` (the protocol's bytes), :mod:`~firefly_vlp.live.blocks` (log
  blocks and merging their packets), :mod:`~firefly_vlp.live.variables` (which log variable is
  which stream).

Because the emulator serves a flight as the Crazyflie logs it (whole ms, float32, logged units)
and live reads it back through the same mapping, ``live`` on an emulated flight gives the
estimates of ``locate`` on that flight, to float32 precision.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from firefly_vlp.errors import InputError
from firefly_vlp.io.testbed_toml import testbed_from_table
from firefly_vlp.testbed import PRESETS, Testbed, preset

#: What to install when cflib is missing.
EXTRA_HINT = "firefly live needs Bitcraze's cflib: pip install 'firefly-vlp[crazyflie]'"


def load_testbed(value: str) -> Testbed:
    """A testbed from a preset name, a flight folder (its ``flight.toml``) or a TOML file with a
    ``[testbed]`` table."""
    if value in PRESETS:
        return preset(value)
    path = Path(value)
    if path.is_dir():
        path = path / "flight.toml"
    if not path.is_file():
        raise InputError(f"{value}: not a testbed preset ({', '.join(sorted(PRESETS))}) nor a TOML file")
    try:
        table = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    return testbed_from_table(table.get("testbed", table), f"{path}: testbed")


__all__ = ["EXTRA_HINT", "load_testbed"]
