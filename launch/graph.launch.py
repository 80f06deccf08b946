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

"""The node graph of Fig. 18 for ros2 launch: ``ros2 launch biped_control graph.launch.py``.

The same graph as ``launch_graph`` in processes mode, from the same node plan
(:func:`biped_control.run.graph_config.node_plan`) and the same graph file: one node per process,
each with the parameters launch_graph gives it, and, when the graph file has a push, a gait
change or ``bag: true``, the ``graph_scenario`` process (launch_graph's scenario and recorder
nodes).  The plant ends when it reaches the duration (``exit_when_done``), and the launch
with it.  Run it from the folder in which synthesize_gait wrote ``out/synergy/`` (the graph
file's synergy paths are relative to it).  Arguments: ``config:=<graph.yaml>`` (default: the
package's config/graph.yaml).  An including launch file can push a namespace
(launch_ros.actions.PushRosNamespace) or remap topics (SetRemap) for every node.

launch_graph remains the main job: it needs neither launch nor launch_ros, and adds the run
folder's summary and plots.
"""

from __future__ import annotations

from pathlib import Path
import time

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction
from launch.actions import RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from biped_control.run.graph_config import load_graph_config, node_plan

PACKAGE = 'biped_control'


def graph_processes(cfg: dict, bag: str | None = None) -> list[dict]:
    """Return the processes of the graph: [{executable, name, parameters, arguments}].

    The node plan's nodes, in its order (the executable of a node is its module's console
    script); the plant with ``exit_when_done`` as in launch_graph's processes mode.  Then
    ``graph_scenario`` when the graph has a push, a gait change or a bag (``bag``: its folder).
    """
    out = []
    for mod, _, name, params in node_plan(cfg):
        if mod == 'plant_simulator':
            params = {**params, 'exit_when_done': True}
        out.append({'executable': mod, 'name': name, 'parameters': params, 'arguments': []})
    if cfg.get('push') or cfg.get('gait_change') or cfg['bag']:
        args = ['--config', cfg['path']] if cfg.get('path') else []
        if cfg['bag']:
            run = Path(cfg['out']) / time.strftime('%Y%m%d-%H%M%S')     # as launch_graph's
            args += ['--bag', bag or str(run / 'bag')]
        out.append({'executable': 'graph_scenario', 'name': None, 'parameters': {},
                    'arguments': args})
    return out


def _nodes(context, *args, **kwargs) -> list:
    """Build the graph's actions from the graph file named by the ``config`` argument."""
    path = LaunchConfiguration('config').perform(context) or None
    cfg = load_graph_config(path)
    cfg['path'] = str(Path(path).resolve()) if path else ''
    actions = []
    plant = None
    for p in graph_processes(cfg):
        node = Node(package=PACKAGE, executable=p['executable'], name=p['name'],
                    parameters=[p['parameters']] if p['parameters'] else None,
                    arguments=p['arguments'], output='screen')
        plant = node if p['executable'] == 'plant_simulator' else plant
        actions.append(node)
    if plant is not None:
        actions.append(RegisterEventHandler(OnProcessExit(target_action=plant, on_exit=[
            LogInfo(msg='graph.launch.py: the plant ended; stopping the graph'),
            EmitEvent(event=Shutdown(reason='the plant ended'))])))
    return actions


def generate_launch_description() -> LaunchDescription:
    """Return the launch description: the ``config`` argument and the graph it names."""
    return LaunchDescription([
        DeclareLaunchArgument('config', default_value='',
                              description='graph file (default: config/graph.yaml of the '
                                          'package)'),
        OpaqueFunction(function=_nodes),
    ])
