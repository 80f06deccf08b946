# Copyright 2026 The biped_control Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""Bags as rosbag2 Jazzy writes them, recorded from messages as they come off the wire.

rosbag2 Jazzy (``ros2 bag record -s mcap``) writes metadata version 9 with ``ros_distro:
jazzy``, fully qualified topic names, the offered QoS and the RIHS01 type hash of every topic,
both in metadata.yaml and in the MCAP file (channel metadata ``offered_qos_profiles`` and
``topic_type_hash``, the ``rosbag2`` metadata record).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import get_typestore, Stores
import yaml

from biped_control.plant.model import COORDS
from biped_control.plant.simulation import TRANSDUCER_ORDER
from biped_control.run.recording import BagWriter, read_run, RECORDED

from test_recording import joint_state

#: RIHS01 hashes of the recorded types as rclpy 7.1 (Jazzy) reports them for a publisher.
JAZZY_HASHES = {
    'sensor_msgs/msg/JointState':
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e',
    'sensor_msgs/msg/Imu':
        'RIHS01_7d9a00ff131080897a5ec7e26e315954b8eae3353c3f995c55faf71574000b5b',
    'geometry_msgs/msg/PoseStamped':
        'RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8',
    'geometry_msgs/msg/Vector3Stamped':
        'RIHS01_d4829622288cbb443886e7ea94ea5671a3b1be6bab4ad04224432a65f7d7887a',
}


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> object:
    """Write a small bag of joint states and foot forces; return its folder."""
    path = tmp_path_factory.mktemp('bag') / 'bag'
    w = BagWriter(path)
    for k in range(3):
        ns = 2_000_000 * k
        w.write('joint_states', ns, joint_state(ns, COORDS, [0.1] * 8, [0.0] * 8, [0.0] * 8))
        w.write('/foot_forces', ns, joint_state(ns, TRANSDUCER_ORDER, effort=[1.0] * 6))
    w.close()
    w.close()                                  # a second close (launch_graph's finally) is a no-op
    return path


def test_metadata_yaml_as_rosbag2_jazzy(bag) -> None:
    """Check version 9, ros_distro jazzy, absolute topic names, QoS list and type hashes."""
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['ros_distro'] == 'jazzy'
    assert info['storage_identifier'] == 'mcap'
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == {'/' + t for t in RECORDED}       # `--topics /joint_states` selects
    assert topics['/joint_states']['message_count'] == 3
    assert topics['/foot_forces']['message_count'] == 3
    for name, t in topics.items():
        md = t['topic_metadata']
        assert md['type'] == RECORDED[name[1:]] and md['serialization_format'] == 'cdr'
        assert md['type_description_hash'] == JAZZY_HASHES[md['type']]
        (qos,) = md['offered_qos_profiles']                  # v9: a list, not a YAML string
        assert (qos['reliability'], qos['durability']) == ('reliable', 'volatile')
        assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}


def test_mcap_file_as_rosbag2_jazzy(bag) -> None:
    """Check the MCAP file itself: channel type hashes, serialized metadata, no rosbags distro."""
    (mcap,) = bag.glob('*.mcap')
    data = mcap.read_bytes()
    assert data.startswith(b'\x89MCAP0\r\n')
    for ty in ('sensor_msgs/msg/JointState', 'sensor_msgs/msg/Imu'):
        assert b'topic_type_hash' + len(JAZZY_HASHES[ty]).to_bytes(4, 'little') \
            + JAZZY_HASHES[ty].encode() in data
    assert b'ros_distro: jazzy' in data and b'ros_distro: rosbags' not in data
    assert b'serialized_metadata' in data
    with Reader(bag) as r:
        conns = {c.topic: c for c in r.connections}
        assert conns['/joint_states'].digest == JAZZY_HASHES['sensor_msgs/msg/JointState']
        assert sum(1 for _ in r.messages(connections=[conns['/joint_states']])) == 3


def test_read_run_reads_bags_with_relative_topic_names(tmp_path) -> None:
    """Check that read_run still reads a bag written with topic names without the ``/``."""
    w = Writer(tmp_path / 'old', version=8)
    w.open()
    c = w.add_connection('joint_states', 'sensor_msgs/msg/JointState',
                         typestore=get_typestore(Stores.ROS2_JAZZY))
    for k in range(4):
        w.write(c, k, joint_state(2_000_000 * k, COORDS, [0.5 * k] * 8, [0.0] * 8, [0.0] * 8))
    w.close()
    run = read_run(tmp_path / 'old')
    np.testing.assert_allclose(run['q'][:, 0], 0.5 * np.arange(4))


@pytest.mark.ros
def test_recorded_wire_bytes_are_exact_and_hashes_match(rclpy_context, tmp_path) -> None:
    """Check the recorder's path: bytes off the wire are what rosbags writes and reads.

    A foot_forces message (JointState with empty position and velocity) published by rclpy and
    received raw is byte for byte the rosbags serialization (rclpy's own serialize_message
    pads it), and the publisher's type hash is the one the bag records.
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from biped_control.nodes.common import QOS_CONTROL, QOS_RECORD

    node = Node('bag_wire_test', context=rclpy_context)
    got = []
    try:
        pub = node.create_publisher(JointState, 'foot_forces', QOS_CONTROL)
        node.create_subscription(JointState, 'foot_forces', got.append, QOS_RECORD, raw=True)
        msg = JointState(name=list(TRANSDUCER_ORDER), effort=[1.5, 2.0, 0.0, 3.25, 0.0, 4.0])
        msg.header.stamp.sec, msg.header.stamp.nanosec = 1, 250_000_000
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(node)
        end = time.monotonic() + 10.0
        while not got and time.monotonic() < end:
            if pub.get_subscription_count():
                pub.publish(msg)
            ex.spin_once(timeout_sec=0.05)
        assert got, 'no message received'
        info = node.get_publishers_info_by_topic('/foot_forces')
        assert str(info[0].topic_type_hash) == JAZZY_HASHES['sensor_msgs/msg/JointState']
        ex.shutdown()
    finally:
        node.destroy_node()
    wire = bytes(got[0])
    exact = joint_state(1_250_000_000, TRANSDUCER_ORDER, effort=msg.effort.tolist())
    assert wire == exact
    assert len(serialize_message(msg)) > len(wire)     # why the tests write rosbags' bytes
    w = BagWriter(tmp_path / 'bag')
    w.write('foot_forces', 1_250_000_000, wire)
    w.close()
    run = read_run(tmp_path / 'bag')
    np.testing.assert_allclose(run['forces'], [msg.effort.tolist()])
