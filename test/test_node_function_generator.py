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

"""function_generator in a real rclpy graph: its program equals the synergy's on sim time."""

import os
import subprocess
import sys

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory

from biped_control.plant.model import COORDS
from biped_control.nodes.common import QOS_PROGRAM
from biped_control.nodes.function_generator import FunctionGenerator
from biped_control.nodes.programs import grid_start

pytestmark = pytest.mark.ros


@pytest.mark.parametrize('joint', ['l_knee', 'r_hip_pitch', 'trunk_pitch'])
def test_program_matches_the_synergy_on_sim_time(rclpy_context, synergy_file, spin_until, joint):
    """With /clock at t = 1.3 s and t0 = 0.5 s the window is the synergy at t - t0."""
    from biped_control.synthesis.synergy import Synergy
    syn = Synergy.load(synergy_file)
    fg = FunctionGenerator(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file)), Parameter('joint', value=joint),
        Parameter('t0', value=0.5), Parameter('use_sim_time', value=True)])
    probe = fg.__class__.__mro__[2]('probe', context=rclpy_context)   # a plain rclpy Node
    clock = probe.create_publisher(Clock, '/clock', 10)
    got = []
    probe.create_subscription(JointTrajectory, f'program/{joint}', got.append, QOS_PROGRAM)
    ex = SingleThreadedExecutor(context=rclpy_context)
    ex.add_node(fg)
    ex.add_node(probe)
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = 1, 300_000_000
    assert spin_until(ex, lambda: (clock.publish(msg) or True)
                      and fg.program_clock.now_ns == 1_300_000_000)
    assert fg.get_parameter('use_sim_time').value is False     # the node runs on /clock
    assert spin_until(ex, lambda: any(m.header.stamp.sec == 1 for m in got))
    m = [m for m in got if m.header.stamp.sec == 1][-1]
    assert m.joint_names == [joint] and len(m.points) == fg.p['points']
    t = np.array([1.3 + p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                  for p in m.points]) - 0.5
    k = COORDS.index(joint)
    np.testing.assert_allclose([p.positions[0] for p in m.points], syn.evaluate(t, 0, k),
                               atol=1e-12)
    np.testing.assert_allclose([p.velocities[0] for p in m.points], syn.evaluate(t, 1, k),
                               atol=1e-9)
    np.testing.assert_allclose([p.accelerations[0] for p in m.points], syn.evaluate(t, 2, k),
                               atol=1e-6)
    fg.destroy_node()
    probe.destroy_node()


def test_bad_parameters_are_refused(rclpy_context, synergy_file, spin_until):
    """An unknown joint or a window shorter than the period fails with a clear message."""
    with pytest.raises(ValueError, match='joint must be one of'):
        FunctionGenerator(context=rclpy_context, parameter_overrides=[
            Parameter('synergy_file', value=str(synergy_file)),
            Parameter('joint', value='l_elbow')])
    with pytest.raises(ValueError, match='window must be >= 2 publish_period'):
        FunctionGenerator(context=rclpy_context, parameter_overrides=[
            Parameter('synergy_file', value=str(synergy_file)), Parameter('joint', value='l_knee'),
            Parameter('window', value=0.01), Parameter('publish_period', value=0.05)])
    with pytest.raises(ValueError, match='joint must be one of'):     # no silent default
        FunctionGenerator(context=rclpy_context, parameter_overrides=[
            Parameter('synergy_file', value=str(synergy_file))])
    fg = FunctionGenerator(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file)), Parameter('joint', value='l_knee')])
    res = fg.set_parameters([Parameter('window', value=-1.0)])
    assert not res[0].successful and fg.p['window'] == 0.2
    res = fg.set_parameters([Parameter('publish_period', value=0.04)])
    assert res[0].successful and fg.p['publish_period'] == 0.04
    # the cross-parameter rule holds on set too: window >= 2 publish_period
    res = fg.set_parameters([Parameter('publish_period', value=0.15)])
    assert not res[0].successful and 'window must be >= 2' in res[0].reason
    assert fg.p['publish_period'] == 0.04
    res = fg.set_parameters([Parameter('use_sim_time', value=True)])
    assert not res[0].successful
    fg.destroy_node()


def test_executable_exits_2_with_a_clear_message(tmp_path):
    """A missing synergy file ends the process with status 2 and one line, no traceback."""
    r = subprocess.run([sys.executable, '-m', 'biped_control.nodes.function_generator',
                        '--ros-args', '-p', f'synergy_file:={tmp_path / "missing.npz"}',
                        '-p', 'joint:=l_knee'],
                       capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert r.returncode == 2, r.stderr
    assert 'not a biped_control synergy file' in r.stderr and 'Traceback' not in r.stderr


def test_parameters_from_the_params_file(synergy_file, tmp_path):
    """config/nodes.yaml configures a node through --params-file (the ros2 run way)."""
    import rclpy
    from rclpy.context import Context
    import yaml
    from biped_control.params import default_config_path
    data = yaml.safe_load(default_config_path('nodes.yaml').read_text())
    data['/**']['ros__parameters']['synergy_file'] = str(synergy_file)
    data['/**/fg_r_knee']['ros__parameters']['window'] = 0.3
    f = tmp_path / 'nodes.yaml'
    f.write_text(yaml.safe_dump(data))
    ctx = Context()
    rclpy.init(context=ctx, args=['--ros-args', '--params-file', str(f)])
    try:
        fg = FunctionGenerator(context=ctx, cli_args=['--ros-args', '-r', '__node:=fg_r_knee'])
        assert fg.p['joint'] == 'r_knee' and fg.p['window'] == 0.3
        # use_sim_time: true in the params file is switched off (no node runs on sim time)
        assert fg.get_parameter('use_sim_time').value is False
        fg.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)


def test_a_publish_offset_publishes_the_grid_window_later(rclpy_context, synergy_file):
    """A publish_offset delays when a window goes out, not where it starts.

    With 0.04 s, slot k's window (starting on the grid at k 0.1 s) goes out at the first
    /clock at or after k 0.1 + 0.04 s; an offset of a whole period is refused.
    """
    over = [Parameter('synergy_file', value=str(synergy_file)), Parameter('joint', value='l_knee')]
    fg = FunctionGenerator(context=rclpy_context, parameter_overrides=over + [
        Parameter('publish_offset', value=0.04)])
    sent = []
    fg.publish_window = lambda now_ns=None: sent.append((fg.program_clock.now_ns, now_ns))
    for ms in range(0, 300, 20):                       # /clock every 20 ms
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(ms * 1_000_000, 1_000_000_000)
        fg.program_clock.on_clock(c)
    clock_ms = [a // 1_000_000 for a, _ in sent]
    assert clock_ms == [0, 140, 240]                   # slot 0 at once, then 0.1 + 0.04, ...
    starts = [fg.window_at(grid_start(due, 0.1)).header.stamp for _, due in sent]
    assert [s.sec + s.nanosec * 1e-9 for s in starts] == pytest.approx([0.0, 0.1, 0.2])
    fg.destroy_node()
    with pytest.raises(ValueError, match='publish_offset must be < publish_period'):
        FunctionGenerator(context=rclpy_context, parameter_overrides=over + [
            Parameter('publish_offset', value=0.1)])
