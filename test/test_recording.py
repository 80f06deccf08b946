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

"""Run records: CDR messages as they arrive off the wire into an MCAP bag and back."""

import numpy as np
from rosbags.typesys import get_typestore, Stores

from biped_control.plant.model import COORDS
from biped_control.plant.simulation import TRANSDUCER_ORDER
from biped_control.run.recording import BagWriter, read_run

TYPES = get_typestore(Stores.ROS2_JAZZY)
JointState = TYPES.types['sensor_msgs/msg/JointState']
Header = TYPES.types['std_msgs/msg/Header']
Time = TYPES.types['builtin_interfaces/msg/Time']


def joint_state(ns: int, names, position=(), velocity=(), effort=()) -> bytes:
    """Return a JointState stamped ``ns`` as CDR bytes, exactly as they come off the wire.

    Not rclpy's ``serialize_message``: it pads a message with empty float64 sequences.
    """
    msg = JointState(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9),
                                   frame_id=''),
                     name=list(names), position=np.array(position, dtype=float),
                     velocity=np.array(velocity, dtype=float),
                     effort=np.array(effort, dtype=float))
    return bytes(TYPES.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def test_bag_round_trip(tmp_path):
    """Joint states and foot forces written as CDR bytes read back unchanged (MCAP)."""
    w = BagWriter(tmp_path / 'bag')
    for k in range(5):
        ns = 2_000_000 * k
        w.write('joint_states', ns, joint_state(ns, COORDS, [0.1 * k] * 8, [0.2] * 8,
                                                [1.0 * k] * 8))
        w.write('foot_forces', ns, joint_state(ns, TRANSDUCER_ORDER, effort=[float(k)] * 6))
    w.close()
    assert w.count == 10
    assert list((tmp_path / 'bag').glob('*.mcap'))
    run = read_run(tmp_path / 'bag')
    np.testing.assert_allclose(run['t'], 0.002 * np.arange(5))
    np.testing.assert_allclose(run['q'][:, 3], 0.1 * np.arange(5))
    np.testing.assert_allclose(run['forces'][:, 0], np.arange(5))
