"""Two real rclpy nodes in one process exchange every bcg_msgs type over DDS."""

from __future__ import annotations

import pytest
from helpers import spin_until
from msgsamples import cdr
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

import bcg_msgs_py as bm

pytestmark = pytest.mark.ros

TOPIC = {t: '/test/' + t.rsplit('/', 1)[1].lower() for t in bm.MSG_TYPES}
COPIES = 5


def test_every_type_crosses_dds(context, samples):
    qos = QoSProfile(depth=COPIES * 2, reliability=ReliabilityPolicy.RELIABLE)
    talker = Node('bcg_test_talker', context=context)
    listener = Node('bcg_test_listener', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(talker)
    executor.add_node(listener)
    try:
        received: dict[str, list] = {t: [] for t in bm.MSG_TYPES}
        raw_received: list[bytes] = []
        publishers = {}
        for msgtype in bm.MSG_TYPES:
            cls = type(bm.to_rclpy(samples[msgtype]))
            publishers[msgtype] = talker.create_publisher(cls, TOPIC[msgtype], qos)
            listener.create_subscription(
                cls, TOPIC[msgtype], lambda m, t=msgtype: received[t].append(m), qos
            )
        raw_cls = type(bm.to_rclpy(samples[bm.PRESSURE_CHUNK]))
        listener.create_subscription(
            raw_cls, TOPIC[bm.PRESSURE_CHUNK], raw_received.append, qos, raw=True
        )
        assert spin_until(
            executor,
            lambda: all(p.get_subscription_count() >= 1 for p in publishers.values()),
            timeout=10.0,
        ), 'discovery on loopback did not match the publishers within 10 s'
        assert spin_until(
            executor,
            lambda: publishers[bm.PRESSURE_CHUNK].get_subscription_count() >= 2,
            timeout=10.0,
        )
        for _ in range(COPIES):
            for msgtype, publisher in publishers.items():
                publisher.publish(bm.to_rclpy(samples[msgtype]))
        assert spin_until(
            executor,
            lambda: (
                all(len(v) >= COPIES for v in received.values()) and len(raw_received) >= COPIES
            ),
            timeout=10.0,
        ), {t: len(v) for t, v in received.items()}
        for msgtype, msgs in received.items():
            assert len(msgs) == COPIES, msgtype
            for msg in msgs:
                assert cdr(bm.from_rclpy(msg)) == cdr(samples[msgtype]), msgtype
        # the serialized bytes a raw subscription gets decode with rosbags to the same message
        want = cdr(samples[bm.PRESSURE_CHUNK])
        for raw in raw_received:
            back = bm.typestore().deserialize_cdr(raw, bm.PRESSURE_CHUNK)
            assert cdr(back) == want
    finally:
        executor.shutdown()
        talker.destroy_node()
        listener.destroy_node()
