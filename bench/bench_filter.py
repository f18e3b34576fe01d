#!/usr/bin/env python
"""Throughput of the streaming body filter (and the core) against an lfilter floor (not a test).

Now the ``core`` section of ``bcg bench`` (:mod:`bcg_nodes.bench`): samples/s of the body
filter in one call and in 50- and 500-sample chunks, of aorta + body, and of the core with the
wave analysis, each against ``scipy.signal.lfilter`` of a 10th-order filter on the same data
in the same chunks, measured in the same run. The whole benchmark (graph, latency, memory,
processes) is ``bcg bench``.

Usage::

    python bench/bench_filter.py [--quick] [--json]
"""

from __future__ import annotations

import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from bcg_nodes.bench import main  # noqa: E402

if __name__ == '__main__':
    raise SystemExit(main(['--sections', 'core', *sys.argv[1:]]))
