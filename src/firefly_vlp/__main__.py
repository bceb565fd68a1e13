"""``python -m firefly_vlp``: the ``firefly`` command."""

import sys

from firefly_vlp.launch import main

sys.exit(main())
