"""``python -m bcg_nodes.bench``: the same as ``bcg bench``."""

import sys

from bcg_nodes.bench import main

sys.exit(main())
