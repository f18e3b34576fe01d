"""The bcg_msgs interface definitions, registered in a rosbags typestore.

The ``.msg`` files in ``ros_ws/src/bcg_msgs/msg`` are the one source of truth. This module
reads them (from the source tree when this package runs from a checkout, else from the
installed ``share/bcg_msgs/msg`` of an ament prefix) and registers them on top of the ROS 2
Jazzy base store of :mod:`rosbags`, so bags with our types can be written and read with no
ROS runtime.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

PACKAGE = 'bcg_msgs'

PRESSURE_CHUNK = 'bcg_msgs/msg/PressureChunk'
"""Aortic pressure chunk: P0 inlet, P1 arch, P2 outlet (Pa)."""
FORCE_CHUNK = 'bcg_msgs/msg/ForceChunk'
"""Force-BCG chunk (N)."""
LIMB_BCG_CHUNK = 'bcg_msgs/msg/LimbBcgChunk'
"""Limb-BCG chunk: scale displacement (m), wrist displacement (m), wrist acceleration (m/s^2)."""
SIGNAL_CHUNK = 'bcg_msgs/msg/SignalChunk'
"""One measured signal's chunk (``samples``, in the SI unit its topic names: m, N, m/s^2, V)."""
WAVE = 'bcg_msgs/msg/Wave'
"""One labelled wave of one beat."""
WAVE_PAIR = 'bcg_msgs/msg/WavePair'
"""Interval and wave-to-wave amplitude between two consecutive waves."""
SIGNAL_WAVES = 'bcg_msgs/msg/SignalWaves'
"""The waves and pairs of one signal in one beat."""
BEAT_FEATURES = 'bcg_msgs/msg/BeatFeatures'
"""Per-beat features of the scale, wrist and force BCG."""
BP_VALUE = 'bcg_msgs/msg/BpValue'
"""One estimated BP feature: value, 1-SD uncertainty (its SI unit), valid, reason, calibrated."""
BP_ESTIMATE = 'bcg_msgs/msg/BpEstimate'
"""Per-beat BP features from the BCG waves: PWV (m/s), PTT (s), PP, DBP, MBP, SBP (Pa), PPA."""

CHUNK_TYPES = (PRESSURE_CHUNK, FORCE_CHUNK, LIMB_BCG_CHUNK, SIGNAL_CHUNK)
"""The sampled-signal chunk types: header, sample_rate, first_sample_index, float64 arrays."""
MSG_TYPES = (
    PRESSURE_CHUNK,
    FORCE_CHUNK,
    LIMB_BCG_CHUNK,
    SIGNAL_CHUNK,
    WAVE,
    WAVE_PAIR,
    SIGNAL_WAVES,
    BEAT_FEATURES,
    BP_VALUE,
    BP_ESTIMATE,
)
"""Every bcg_msgs type."""


def msg_dir() -> Path:
    """Return the directory holding the bcg_msgs ``.msg`` files.

    Looked up in order: ``$BCG_MSGS_DIR``; ``ros_ws/src/bcg_msgs/msg`` of the checkout this
    package was imported from; ``share/bcg_msgs/msg`` under each prefix of
    ``$AMENT_PREFIX_PATH`` and under ``sys.prefix``.

    Raises:
        FileNotFoundError: No directory with the definitions was found; the message lists
            every place that was tried.
    """
    candidates: list[Path] = []
    if os.environ.get('BCG_MSGS_DIR'):
        candidates.append(Path(os.environ['BCG_MSGS_DIR']))
    candidates.append(Path(__file__).resolve().parents[1] / 'ros_ws' / 'src' / PACKAGE / 'msg')
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    prefixes.append(sys.prefix)
    candidates += [Path(p) / 'share' / PACKAGE / 'msg' for p in prefixes]
    for path in candidates:
        if all((path / f'{name.rsplit("/", 1)[1]}.msg').is_file() for name in MSG_TYPES):
            return path
    tried = ', '.join(str(p) for p in candidates)
    raise FileNotFoundError(
        f'bcg_msgs .msg definitions not found (tried {tried}); run from a limb-bcg checkout, '
        'install bcg_msgs, or set BCG_MSGS_DIR to its msg directory'
    )


def msg_text(msgtype: str) -> str:
    """Return the ``.msg`` source text of one bcg_msgs type, e.g. ``'bcg_msgs/msg/Wave'``."""
    if msgtype not in MSG_TYPES:
        raise KeyError(f'{msgtype!r} is not a bcg_msgs type; known: {", ".join(MSG_TYPES)}')
    return (msg_dir() / f'{msgtype.rsplit("/", 1)[1]}.msg').read_text()


@functools.cache
def typestore() -> Typestore:
    """Return the shared rosbags typestore: ROS 2 Jazzy base types plus every bcg_msgs type.

    The store is built once per process and must not be modified by callers.
    """
    store = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for msgtype in MSG_TYPES:
        types.update(get_types_from_msg(msg_text(msgtype), msgtype))
    store.register(types)
    return store
