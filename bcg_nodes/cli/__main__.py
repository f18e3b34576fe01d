"""``python -m bcg_nodes.cli ARGS``: the ``bcg`` command."""

import sys

from bcg_nodes.cli import main

sys.exit(main())
