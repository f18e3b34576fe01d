"""The graph's topic names, the message type each carries, and the rclpy class of a type.

Every module that publishes, subscribes, records or reads a topic takes its name from here,
so a renamed topic changes in one place. Names are absolute; a subject's pipeline lives
under a namespace (``/subject_03/bcg/limb``), built by :func:`namespaced`.

This module imports no ROS package at import time: :func:`message_class` imports the
generated rclpy class of a type only when it is asked for one.
"""

from __future__ import annotations

import importlib

__all__ = [
    'BEATS',
    'BP_ESTIMATE',
    'CHUNK_TOPICS',
    'CLOCK',
    'DIAGNOSTICS',
    'FORCE',
    'FORCE_ASCENDING',
    'FLAGGED_SPANS',
    'FORCE_DESCENDING',
    'GRAPH_TOPICS',
    'LIMB',
    'MEASURED_BEATS',
    'MEASURED_BP_ESTIMATE',
    'MEASURED_ECG',
    'MEASURED_ENSEMBLE',
    'MEASURED_SCALE',
    'MEASURED_SCALE_FORCE',
    'MEASURED_STREAMS',
    'MEASURED_WRIST',
    'PRESSURE',
    'TOPIC_TYPES',
    'message_class',
    'namespaced',
]

PRESSURE = '/bp/aortic'
"""P0 (inlet), P1 (arch), P2 (outlet) aortic pressures, Pa (``bcg_msgs/msg/PressureChunk``)."""
FORCE = '/bcg/force'
"""Force BCG of paper eq. 1, N (``bcg_msgs/msg/ForceChunk``)."""
FORCE_ASCENDING = '/bcg/force/ascending'
"""The ascending-aorta term of eq. 1, N."""
FORCE_DESCENDING = '/bcg/force/descending'
"""The descending-aorta term of eq. 1, N."""
LIMB = '/bcg/limb'
"""Scale displacement (m) and wrist acceleration (m/s^2) (``bcg_msgs/msg/LimbBcgChunk``)."""
BEATS = '/bcg/beats'
"""Per-beat I/J/K and J/K/L waves (``bcg_msgs/msg/BeatFeatures``)."""
BP_ESTIMATE = '/bcg/bp_estimate'
"""Per-beat BP features (PWV m/s, PTT s, PP / DBP / MBP / SBP Pa, PPA) estimated from the
model's beats (``bcg_msgs/msg/BpEstimate``; the bp_estimator node)."""
DIAGNOSTICS = '/diagnostics'
"""Every node's health (``diagnostic_msgs/msg/DiagnosticArray``)."""
CLOCK = '/clock'
"""Simulated time of a replay (``rosgraph_msgs/msg/Clock``)."""
FLAGGED_SPANS = '/bp/flagged_spans'
"""The played record's flagged spans (the import's) as JSON (``std_msgs/msg/String``,
transient local; :mod:`bcg_msgs_py.spans`)."""
MEASURED_SCALE = '/measured/scale_displacement'
"""Measured scale displacement BCG, m (``bcg_msgs/msg/SignalChunk``; ``bcg import --signal``)."""
MEASURED_SCALE_FORCE = '/measured/scale_force'
"""Measured scale force BCG, N (``bcg_msgs/msg/SignalChunk``)."""
MEASURED_WRIST = '/measured/wrist_acceleration'
"""Measured wrist acceleration along the head-to-foot axis, m/s^2 (``bcg_msgs/msg/SignalChunk``;
the axis and its sign in the bag metadata, :mod:`bcg_msgs_py.measured`)."""
MEASURED_ECG = '/measured/ecg'
"""ECG recorded with a measured BCG, V (``bcg_msgs/msg/SignalChunk``)."""
MEASURED_BEATS = '/measured/beats'
"""Per-beat waves of the measured BCG (``bcg_msgs/msg/BeatFeatures``)."""
MEASURED_ENSEMBLE = '/measured/ensemble'
"""N-beat ensemble averages of the measured BCG's waves (``bcg_msgs/msg/BeatFeatures``)."""
MEASURED_BP_ESTIMATE = '/measured/bp_estimate'
"""Per-beat BP features estimated from the measured beats (``bcg_msgs/msg/BpEstimate``)."""
MEASURED_STREAMS: dict[str, str] = {
    MEASURED_SCALE: 'm',
    MEASURED_SCALE_FORCE: 'N',
    MEASURED_WRIST: 'm/s^2',
    MEASURED_ECG: 'V',
}
"""The measured sample topics -> the SI unit of their samples on the wire."""

TOPIC_TYPES: dict[str, str] = {
    PRESSURE: 'bcg_msgs/msg/PressureChunk',
    FORCE: 'bcg_msgs/msg/ForceChunk',
    FORCE_ASCENDING: 'bcg_msgs/msg/ForceChunk',
    FORCE_DESCENDING: 'bcg_msgs/msg/ForceChunk',
    LIMB: 'bcg_msgs/msg/LimbBcgChunk',
    BEATS: 'bcg_msgs/msg/BeatFeatures',
    BP_ESTIMATE: 'bcg_msgs/msg/BpEstimate',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    FLAGGED_SPANS: 'std_msgs/msg/String',
    MEASURED_SCALE: 'bcg_msgs/msg/SignalChunk',
    MEASURED_SCALE_FORCE: 'bcg_msgs/msg/SignalChunk',
    MEASURED_WRIST: 'bcg_msgs/msg/SignalChunk',
    MEASURED_ECG: 'bcg_msgs/msg/SignalChunk',
    MEASURED_BEATS: 'bcg_msgs/msg/BeatFeatures',
    MEASURED_ENSEMBLE: 'bcg_msgs/msg/BeatFeatures',
    MEASURED_BP_ESTIMATE: 'bcg_msgs/msg/BpEstimate',
}
"""Topic (without namespace) -> ROS message type name (``package/msg/Type``)."""

CHUNK_TOPICS = (PRESSURE, FORCE, LIMB)
"""The sample streams of the pipeline, upstream first."""
GRAPH_TOPICS = (PRESSURE, FORCE, LIMB, BEATS)
"""What the four pipeline nodes publish, upstream first."""


def namespaced(namespace: str, topic: str) -> str:
    """``topic`` under ``namespace`` (``'subject_03'``, ``'/subject_03/'`` or ``''`` for none)."""
    ns = namespace.strip('/')
    return f'/{ns}{topic}' if ns else topic


def message_class(msgtype: str) -> type:
    """The generated rclpy class of a ROS type name, e.g. ``'bcg_msgs/msg/BeatFeatures'``.

    Raises:
        ValueError: ``msgtype`` is not of the form ``package/kind/Name``.
        ImportError: the package is not built into this environment.
        AttributeError: the package has no such type.
    """
    parts = msgtype.split('/')
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'not a ROS type name: {msgtype!r} (want package/msg/Name)')
    pkg, kind, name = parts
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)
