"""The ``firefly`` command's entry point: ``firefly --version`` answers before anything heavy
is imported (numpy and the localizers take most of a third of a second to import, and the
version needs none of them); every other command goes to :func:`firefly_vlp.cli.main`."""

from __future__ import annotations

import sys
from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if args == ["--version"]:
        from firefly_vlp import __version__

        sys.stdout.write(f"firefly-vlp {__version__}\n")
        return 0
    from firefly_vlp.cli import main as cli_main

    return cli_main(args)
