"""``python -m daemon.cli``: the ``reconfleet`` command."""

import sys

from daemon.cli import main

sys.exit(main())
