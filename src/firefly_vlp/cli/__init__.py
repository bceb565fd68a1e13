"""The ``firefly`` command line, one module per group of commands.

==================== ==========================================================================
module               holds
==================== ==========================================================================
``run``              :func:`main`: parse, run one command, turn errors and signals into exit codes
``parser``           every command's arguments and help (:func:`~.parser.build_parser`)
``common``           what the commands share: reading flights and scenarios, the progress bar
``flights``          ``convert``, ``calibrate``, ``locate``, ``evaluate``, ``bounds``
``simulate``         ``simulate`` (and ``--onto``), ``demo``
``live``             ``live``, ``emulate``
``sweep``            ``sweep``
==================== ==========================================================================

The installed ``firefly`` command is :func:`firefly_vlp.launch.main`, which answers ``--version``
before importing any of these.
"""

from firefly_vlp.cli.run import main

__all__ = ["main"]
