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

"""The scenario node: the graph file's stamped events (a push, a change of S and T).

launch_graph runs it in its own process (:func:`make_scenario`); ``graph_scenario``
(:func:`main`) runs it, with the recorder, as a process of its own for launch/graph.launch.py.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from ..run.graph_config import GAIT_FOLLOWERS, load_graph_config, node_plan
from ..params import ConfigError
from ..stamps import split_ns
from .common import make_executor, QOS_CONTROL, spin_until
from .recorder import make_recorder


def make_scenario(cfg: dict, plan: list, log=print, context_kwargs: dict | None = None):
    """Return the launcher's own node: it sends the scenario's events, stamped with their time.

    A push (geometry_msgs/WrenchStamped on ``push``) and a change of S and T
    (geometry_msgs/Vector3Stamped on ``gait_command``) are each published once, as soon as all
    their subscribers are matched (the plant; every generator and the feedforward), stamped
    with the scenario's time: the plant applies a push from its stamp on and the generators
    switch at the step boundary after theirs, so when the event was sent does not matter and
    a lock-step run repeats exactly, in either mode.  The node also collects the nodes'
    diagnostics (``switch_time``, and the plant's progress in processes mode).
    """
    node = Node('scenario', **(context_kwargs or {}))
    node.events = []                  # [publisher, message, subscribers needed, description]
    node.diagnostics = {}             # node name -> {key: value} of its newest status

    def stamped(msg, t):
        msg.header.stamp.sec, msg.header.stamp.nanosec = split_ns(round(t * 1e9))
        return msg

    if cfg.get('push'):
        pu = cfg['push']
        w = stamped(WrenchStamped(), pu['t'])
        w.header.frame_id = pu['body']
        w.wrench.force.x, w.wrench.force.y, w.wrench.force.z = pu['force']
        node.events.append([node.create_publisher(WrenchStamped, 'push', QOS_CONTROL), w, 1,
                            f"push {pu['force']} N on {pu['body']} at t = {pu['t']:g} s"])
    if cfg.get('gait_change'):
        gc = cfg['gait_change']
        v = stamped(Vector3Stamped(), gc['t'])
        v.vector.x, v.vector.y = gc['S'], gc['T']
        need = sum(1 for mod, *_ in plan if mod in GAIT_FOLLOWERS)
        node.events.append([node.create_publisher(Vector3Stamped, 'gait_command', QOS_CONTROL),
                            v, need, f"gait command S = {gc['S']:g}, T = {gc['T']:g} "
                            f"stamped t = {gc['t']:g} s"])

    def send():
        # the timer may fire once more while Ctrl-C shuts the context down: then do nothing
        if not node.context.ok():
            return
        try:
            for ev in list(node.events):
                pub, msg, need, what = ev
                if pub.get_subscription_count() >= need:
                    pub.publish(msg)
                    node.events.remove(ev)
                    log(f'  sent {what}')
        except Exception:                    # noqa: B902 - rclpy raises several kinds here
            if node.context.ok():
                raise

    def on_diag(msg):
        for st in msg.status:
            node.diagnostics[st.name.lstrip('/')] = {kv.key: kv.value for kv in st.values}

    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, QOS_CONTROL)
    node.create_timer(0.02, send, clock=Clock(clock_type=ClockType.STEADY_TIME))
    return node


def main(argv=None) -> int:
    """``graph_scenario``: the scenario and recorder nodes as a process, for graph.launch.py.

    launch/graph.launch.py starts the node plan; this process sends the graph file's stamped
    events (a push, a change of S and T) and, with ``--bag``, records the bag, until shut down.
    """
    ap = argparse.ArgumentParser(prog='graph_scenario', description=main.__doc__
                                 .splitlines()[0])
    ap.add_argument('--config', default=None, help='graph file (default config/graph.yaml)')
    ap.add_argument('--bag', default=None, help='record a rosbag2 (MCAP) into this new folder')
    argv = list(sys.argv[1:] if argv is None else argv)
    a = ap.parse_args(argv[:argv.index('--ros-args')] if '--ros-args' in argv else argv)
    try:
        cfg = load_graph_config(a.config)
    except ConfigError as exc:
        print(f'graph_scenario: error: {exc}', file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    nodes = []
    try:
        nodes.append(make_scenario(cfg, node_plan(cfg)))
        if a.bag:
            nodes.append(make_recorder({}, Path(a.bag)))
        ex = make_executor()
        for n in nodes:
            ex.add_node(n)
        spin_until(ex)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for n in nodes:
            if hasattr(n, 'bag'):
                n.bag.close()
            n.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
