"""The Python face of the bcg_msgs interfaces: types, numpy conversion and bag I/O.

Everything here works without a ROS runtime except :func:`to_rclpy` / :func:`from_rclpy`,
which need the built ``bcg_msgs`` rclpy package.

* :mod:`bcg_msgs_py.typestore` — the ``.msg`` definitions registered in a rosbags typestore;
* :mod:`bcg_msgs_py.convert` — numpy arrays ⇄ messages (rosbags dataclasses, rclpy classes);
* :mod:`bcg_msgs_py.records` — messages -> the core's records (``BeatRecord``, ``BpEstimate``);
* :mod:`bcg_msgs_py.bag` — rosbag2-compatible MCAP bags;
* :mod:`bcg_msgs_py.output` — the output rule of every writer (overwrite, input, staging);
* :mod:`bcg_msgs_py.stream` — arrays ⇄ chunk streams in bags, with gaps and duplicates found.
"""

from bcg_msgs_py.bag import (
    BagError,
    BagInfo,
    BagMessage,
    BagWriter,
    TopicInfo,
    bag_info,
    incomplete_reason,
    read_messages,
)
from bcg_msgs_py.convert import (
    Chunk,
    as_mapping,
    chunk_arrays,
    chunk_from_cdr,
    chunk_header,
    chunk_signal_names,
    chunk_to_cdr,
    clock_to_cdr,
    from_rclpy,
    make_chunk,
    make_header,
    record_to_cdr,
    stamp_to_ns,
    to_message,
    to_rclpy,
)
from bcg_msgs_py.output import (
    StagedOutput,
    check_file_output,
    check_output,
    write_file_output,
)
from bcg_msgs_py.records import beat_record, bp_estimate, read_bp_estimates, to_record
from bcg_msgs_py.stream import Segment, StreamReport, join_chunks, read_stream, write_stream
from bcg_msgs_py.typestore import (
    BEAT_FEATURES,
    BP_ESTIMATE,
    BP_VALUE,
    CHUNK_TYPES,
    FORCE_CHUNK,
    LIMB_BCG_CHUNK,
    MSG_TYPES,
    PRESSURE_CHUNK,
    SIGNAL_CHUNK,
    SIGNAL_WAVES,
    WAVE,
    WAVE_PAIR,
    msg_dir,
    msg_text,
    typestore,
)

__all__ = [
    'BEAT_FEATURES',
    'BP_ESTIMATE',
    'BP_VALUE',
    'CHUNK_TYPES',
    'FORCE_CHUNK',
    'LIMB_BCG_CHUNK',
    'MSG_TYPES',
    'PRESSURE_CHUNK',
    'SIGNAL_CHUNK',
    'SIGNAL_WAVES',
    'WAVE',
    'WAVE_PAIR',
    'BagError',
    'BagInfo',
    'BagMessage',
    'BagWriter',
    'Chunk',
    'Segment',
    'StagedOutput',
    'StreamReport',
    'TopicInfo',
    'as_mapping',
    'bag_info',
    'beat_record',
    'bp_estimate',
    'check_file_output',
    'check_output',
    'chunk_arrays',
    'chunk_from_cdr',
    'chunk_header',
    'chunk_signal_names',
    'chunk_to_cdr',
    'clock_to_cdr',
    'from_rclpy',
    'incomplete_reason',
    'join_chunks',
    'make_chunk',
    'make_header',
    'msg_dir',
    'msg_text',
    'read_bp_estimates',
    'read_messages',
    'read_stream',
    'record_to_cdr',
    'stamp_to_ns',
    'to_message',
    'to_record',
    'to_rclpy',
    'typestore',
    'write_file_output',
    'write_stream',
]
