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

"""The CDR bytes of nodes.cdr (message lengths, program windows) against other serializers."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

pytestmark = pytest.mark.ros
TYPES = get_typestore(Stores.ROS2_JAZZY)

CASES = [(['l_knee'], 41, True, False), ([f'j{i}' for i in range(8)], 41, False, True),
         (['abc', 'de'], 3, True, True), (['x'], 2, False, False)]


def _reference(names, t, q, v, a, e):
    """Return the same window built with rclpy's classes."""
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    ref = JointTrajectory(joint_names=list(names))
    ref.header.stamp.sec, ref.header.stamp.nanosec = 123, 456_789_012
    for k in range(len(t)):
        p = JointTrajectoryPoint(positions=q[k].tolist(), velocities=v[k].tolist(),
                                 accelerations=[] if a is None else a[k].tolist(),
                                 effort=[] if e is None else e[k].tolist())
        p.time_from_start = Duration(sec=int(t[k] // 10**9), nanosec=int(t[k] % 10**9))
        ref.points.append(p)
    return ref


def _wire(msg) -> bytes:
    """Return ``msg`` as it comes off the wire (rclpy's bytes cut to the CDR length)."""
    from biped_control.nodes.cdr import cdr_bytes
    return cdr_bytes(msg)


@pytest.mark.parametrize('names,n,acc,eff', CASES)
def test_encode_is_what_rclpy_reads_and_decode_reads_rclpy(names, n, acc, eff) -> None:
    """Our bytes read by rclpy give the rclpy-built message; decode reads rclpy's bytes."""
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    from biped_control.nodes.cdr import decode, encode
    rng = np.random.default_rng(n)
    q, v, a, e = (rng.normal(size=(n, len(names))) for _ in range(4))
    a, e = (a if acc else None), (e if eff else None)
    t = np.arange(n, dtype=np.int64) * 5_000_000 + (1_999_999_999 if n == 3 else 0)
    data = encode(123_456_789_012, names, t, q, v, a, e)
    ref = _reference(names, t, q, v, a, e)
    assert deserialize_message(data, JointTrajectory) == ref
    assert len(data) == len(_wire(ref))
    for raw in (data, _wire(ref)):
        w = decode(raw)
        assert w.names == list(names) and w.stamp_ns == 123_456_789_012
        np.testing.assert_array_equal(w.times_ns, t)
        np.testing.assert_array_equal(w.positions, q)
        np.testing.assert_array_equal(w.velocities, v)
        np.testing.assert_array_equal(w.effort, e if eff else np.zeros((n, 0)))


def test_decode_leaves_other_messages_to_rclpy() -> None:
    """Points of different lengths, a short or long buffer, big endian, noise: None."""
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from biped_control.nodes.cdr import decode
    ragged = JointTrajectory(joint_names=['a'], points=[
        JointTrajectoryPoint(positions=[1.0], velocities=[1.0]),
        JointTrajectoryPoint(positions=[1.0, 2.0], velocities=[1.0])])
    data = _wire(ragged)
    assert decode(data) is None
    uniform = _wire(JointTrajectory(joint_names=['a'], points=[
        JointTrajectoryPoint(positions=[1.0], velocities=[1.0])] * 3))
    assert decode(uniform) is not None
    for bad in (uniform[:-8], uniform + b'\x00' * 8, b'\x00\x00' + uniform[2:], b'',
                bytes(range(200))):
        assert decode(bad) is None


def test_the_servo_reads_bytes_and_objects_alike() -> None:
    """read_window: the CDR path and the object path give the same window or the same reason."""
    from rclpy.serialization import deserialize_message
    from trajectory_msgs.msg import JointTrajectory

    from biped_control.nodes.joint_servo import read_window
    from biped_control.nodes.cdr import encode
    t = np.arange(5, dtype=np.int64) * 5_000_000
    q = np.linspace(0, 1, 10).reshape(5, 2)
    data = encode(2_000_000_000, ['a', 'b'], t, q, -q)
    wb, wo = read_window(data), read_window(deserialize_message(data, JointTrajectory))
    for k in ('positions', 'velocities', 'times_ns'):
        np.testing.assert_array_equal(getattr(wb, k), getattr(wo, k))
    assert wb.stamp_ns == wo.stamp_ns == 2_000_000_000
    huge = encode(0, ['a'], t, np.full((5, 1), 1e3), np.zeros((5, 1)))
    nan = encode(0, ['a'], t, np.zeros((5, 1)), np.full((5, 1), np.nan))
    for payload in (huge, nan):
        why = read_window(payload, 1)
        assert why == read_window(deserialize_message(payload, JointTrajectory), 1)
        assert why.startswith('NaN, inf or implausible')
    assert read_window(data, 1).startswith('a point has 2 positions')
    assert read_window(b'\x00\x01\x00\x00garbage', 1).startswith('not a JointTrajectory')
    assert read_window(encode(0, ['a'], t[:1], q[:1, :1], q[:1, :1]), 1).startswith('1 points')


def _messages():
    from geometry_msgs.msg import PoseStamped, Vector3Stamped
    from sensor_msgs.msg import Imu, JointState
    out = []
    for n, (p, v, e) in enumerate(((0, 0, 6), (0, 0, 0), (6, 0, 6), (0, 6, 6), (8, 8, 8),
                                   (1, 0, 0))):
        m = JointState(name=[f'j{k}' for k in range(max(p, v, e, 1))], position=[0.5] * p,
                       velocity=[-1.25] * v, effort=[3.0 + k for k in range(e)])
        m.header.frame_id = 'xyz'[:n % 4]
        m.header.stamp.sec, m.header.stamp.nanosec = n, 1000 * n
        out.append((m, 'sensor_msgs/msg/JointState'))
    imu = Imu()
    imu.header.frame_id = 'imu'
    imu.angular_velocity.y = 0.25
    out.append((imu, 'sensor_msgs/msg/Imu'))
    ps = PoseStamped()
    ps.header.frame_id = 'world'
    ps.pose.position.x = 1.5
    out.append((ps, 'geometry_msgs/msg/PoseStamped'))
    out.append((Vector3Stamped(), 'geometry_msgs/msg/Vector3Stamped'))
    return out


def test_cdr_bytes_are_the_wire_length_and_decode() -> None:
    """The recorder's bytes of a message object have rosbags' exact CDR length and content.

    rosbags' serializer is independent of rclpy's; rclpy's serialize_message is longer for
    every JointState with an empty sequence here (its buffer's estimate).  The bytes are
    nodes.cdr's own writer's: rclpy reads them back to the same message, and they are
    rclpy's bytes up to the padding (which rclpy leaves uninitialized) and the length.
    """
    from rclpy.serialization import deserialize_message, serialize_message

    from biped_control.nodes.cdr import cdr_body_end, cdr_bytes
    longer = 0
    for msg, ty in _messages():
        data = cdr_bytes(msg)
        assert deserialize_message(data, type(msg)) == msg, ty
        ref = serialize_message(msg)[:4 + cdr_body_end(msg)]
        assert len(data) == len(ref), ty
        same = np.frombuffer(data, np.uint8) == np.frombuffer(ref, np.uint8)
        assert np.all(same | (np.frombuffer(data, np.uint8) == 0)), ty   # only padding differs
        back = TYPES.deserialize_cdr(data, ty)          # refuses trailing bytes
        assert len(data) == len(TYPES.serialize_cdr(back, ty)), ty
        longer += len(serialize_message(msg)) > len(data)
        if ty.endswith('JointState'):
            assert list(back.name) == list(msg.name)
            for f in ('position', 'velocity', 'effort'):
                np.testing.assert_array_equal(getattr(back, f), getattr(msg, f))
            assert back.header.frame_id == msg.header.frame_id
            assert back.header.stamp.nanosec == msg.header.stamp.nanosec
    assert longer >= 4


def test_cdr_bytes_of_a_type_the_writer_does_not_know_come_from_rclpy(monkeypatch) -> None:
    """A class with a field type not in the writer's table: rclpy's bytes, cut to the length.

    (No standard message the graph uses has one; here float64 is taken out of the table.)
    """
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from biped_control.nodes import cdr
    monkeypatch.setattr(cdr, '_WRITERS', {})
    monkeypatch.setitem(cdr._FORMAT, 'double', None)
    msg = JointState(name=['a'], effort=[2.0])
    assert cdr._writer(JointState) is None
    data = cdr.cdr_bytes(msg)
    assert len(data) == 4 + cdr.cdr_body_end(msg) < len(serialize_message(msg))
    assert deserialize_message(data, JointState) == msg
    TYPES.deserialize_cdr(data, 'sensor_msgs/msg/JointState')    # refuses trailing bytes
