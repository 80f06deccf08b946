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

"""Run records: rclpy-serialized messages into an MCAP bag and back."""

import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from biped_control.model import COORDS
from biped_control.plant import TRANSDUCER_ORDER
from biped_control.recording import BagWriter, read_run


def test_bag_round_trip(tmp_path):
    """Joint states and foot forces written as CDR bytes read back unchanged (MCAP)."""
    w = BagWriter(tmp_path / 'bag')
    for k in range(5):
        js = JointState(name=list(COORDS), position=[0.1 * k] * 8, velocity=[0.2] * 8,
                        effort=[1.0 * k] * 8)
        js.header.stamp.sec, js.header.stamp.nanosec = 0, 2_000_000 * k
        w.write('joint_states', 2_000_000 * k, serialize_message(js))
        ff = JointState(name=list(TRANSDUCER_ORDER), effort=[float(k)] * 6)
        ff.header.stamp = js.header.stamp
        w.write('foot_forces', 2_000_000 * k, serialize_message(ff))
    w.close()
    assert w.count == 10
    assert list((tmp_path / 'bag').glob('*.mcap'))
    run = read_run(tmp_path / 'bag')
    np.testing.assert_allclose(run['t'], 0.002 * np.arange(5))
    np.testing.assert_allclose(run['q'][:, 3], 0.1 * np.arange(5))
    np.testing.assert_allclose(run['forces'][:, 0], np.arange(5))
