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

"""graph_scenario, the process graph.launch.py starts beside the node plan (no launch needed).

It sends the graph file's stamped events, records the bag until SIGINT (what ros2 launch
sends at shutdown), and ends with one line and exit status 2 on a bad graph file.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from biped_control.nodes.scenario import main as scenario_main
from biped_control.plant.model import COORDS
from biped_control.run.recording import read_run

REPO = Path(__file__).resolve().parents[1]


def test_bad_graph_file_exits_2(tmp_path, capsys) -> None:
    """Check that a missing graph file ends graph_scenario with status 2 and one line."""
    assert scenario_main(['--config', str(tmp_path / 'missing.yaml')]) == 2
    err = capsys.readouterr().err
    assert err.startswith('graph_scenario: error:') and 'missing.yaml' in err


@pytest.mark.ros
def test_sends_the_push_and_records_until_sigint(rclpy_context, tmp_path) -> None:
    """Check the push (stamped with its time) and a bag of what was published, after SIGINT."""
    from geometry_msgs.msg import WrenchStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from biped_control.nodes.common import QOS_CONTROL

    data = yaml.safe_load((REPO / 'config' / 'graph.yaml').read_text())
    data['graph'].update(bag=True, push={'t': 0.5, 'body': 'trunk', 'force': [40.0, 0.0, 0.0]})
    cfg = tmp_path / 'graph.yaml'
    cfg.write_text(yaml.safe_dump(data))
    bag = tmp_path / 'run' / 'bag'
    proc = subprocess.Popen(
        [sys.executable, '-c', 'import sys; from biped_control.nodes.scenario import '
         'main; sys.exit(main())', '--config', str(cfg), '--bag', str(bag)],
        env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    node = Node('scenario_probe', context=rclpy_context)
    pushes = []
    try:
        node.create_subscription(WrenchStamped, 'push', pushes.append, QOS_CONTROL)
        pub = node.create_publisher(JointState, 'joint_states', QOS_CONTROL)
        ex = SingleThreadedExecutor(context=rclpy_context)
        ex.add_node(node)
        end = time.monotonic() + 90.0    # the process's start-up on a loaded machine (once 30 s)
        while (not pushes or not pub.get_subscription_count()) and time.monotonic() < end \
                and proc.poll() is None:
            ex.spin_once(timeout_sec=0.05)
        assert pushes and pub.get_subscription_count(), proc.poll()
        for k in range(3):
            msg = JointState(name=list(COORDS), position=[0.1 * k] * 8, velocity=[0.0] * 8,
                             effort=[0.0] * 8)
            msg.header.stamp.nanosec = 2_000_000 * k
            pub.publish(msg)
        t = time.monotonic() + 0.5                  # the recorder takes them in
        while time.monotonic() < t:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown()
    finally:
        node.destroy_node()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    p = pushes[0]
    assert (p.header.stamp.sec, p.header.stamp.nanosec) == (0, 500_000_000)
    assert p.header.frame_id == 'trunk' and p.wrench.force.x == 40.0
    assert 'sent push' in out
    run = read_run(bag)
    np.testing.assert_allclose(run['q'][:, 0], [0.0, 0.1, 0.2])
