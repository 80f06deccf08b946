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

"""config/nodes.yaml: the node-by-node graph, only what differs from the declared defaults.

It must agree with the architecture (no node on ROS sim time), set nothing a node does not
declare or already has as its default (so that ``-p name:=value`` is the only other source of
a value), give every node of launch_graph's plan the values the plan gives it, and be read by
rcl (its ``/**/`` keys match a node in any namespace).  The README's node-by-node section must
name every node of the plan with its executable.
"""

from __future__ import annotations

import importlib
from pathlib import Path

import pytest
import yaml

from biped_control.run.graph_config import load_graph_config, node_plan

REPO = Path(__file__).resolve().parents[1]
NODES_YAML = REPO / 'config' / 'nodes.yaml'
#: a drive's identity, set for every drive although l_knee is the declared default
IDENTITY = {'joint'}
#: plan values node by node leaves at the default: the plant walks until stopped, waits for no
#: recorder, and the servos add dM when a compensator runs (its sync needs every block)
NOT_FROM_PLAN = {'duration', 'start_state_subscribers', 'use_compensation',
                 'sync_compensation', 'sync'}


def sections(path: Path = NODES_YAML) -> dict[str, dict]:
    """Return {node name or '*': parameters} of a params file (``/**/name`` -> name)."""
    out = {}
    for key, body in yaml.safe_load(path.read_text()).items():
        name = '*' if key == '/**' else key.removeprefix('/**/')
        out[name] = body['ros__parameters']
    return out


def plan(compensation: str = 'transducer') -> dict[str, tuple[str, dict]]:
    """Return {node name: (module, parameters)} of launch_graph's plan for config/graph.yaml.

    With the optional stability monitor, so that nodes.yaml and the README cover it too.
    """
    cfg = load_graph_config(None)
    cfg['compensation'] = compensation
    cfg['stability_monitor'] = True
    cfg['servo_bank'] = False       # node by node: one servo per drive, as drawn in Fig. 18
    return {name: (mod, params) for mod, _, name, params in node_plan(cfg)}


#: The library nodes.yaml gives the synergy_replanner (the optional node of graph.replanner).
REPLANNER_LIBRARY = 'out/synergy/library/index.json'


def optional_nodes() -> dict[str, tuple[str, dict]]:
    """Return the nodes a graph file adds when enabled (graph.replanner), as plan() does.

    Only the nodes themselves: the followers' synergy_library that the replanner needs is
    given by hand node by node (README).
    """
    cfg = load_graph_config(None)
    cfg['replanner'] = {'library': REPLANNER_LIBRARY}
    cfg['servo_bank'] = False
    base = plan()
    return {name: (mod, params) for mod, _, name, params in node_plan(cfg) if name not in base}


def defaults(module: str) -> dict:
    """Return {parameter: declared default} of a node module (its PARAMS)."""
    mod = importlib.import_module(f'biped_control.nodes.{module}')
    return {s.name: s.default for s in mod.PARAMS}


def effective(name: str, secs: dict) -> dict:
    """Return the parameters the file gives node ``name``: the /** section, then its own."""
    return {**secs.get('*', {}), **secs.get(name, {})}


def problems(secs: dict) -> list[str]:
    """Return what is wrong with a parsed params file (empty when nothing is)."""
    out = []
    nodes = {**plan(), **optional_nodes()}
    for name, params in secs.items():
        if 'use_sim_time' in params:
            out.append(f'{name}: sets use_sim_time (no node runs on sim time)')
        if name != '*' and name not in nodes:
            out.append(f'{name}: no such node in the graph')
    for name, (mod, pparams) in nodes.items():
        decl = defaults(mod)
        mine = effective(name, secs)
        for k, v in secs.get(name, {}).items():
            if k not in decl:
                out.append(f'{name}.{k}: not a parameter of {mod}')
            elif v == decl[k] and type(v) is type(decl[k]) and k not in IDENTITY:
                out.append(f'{name}.{k}: {v!r} is the default')
            elif type(v) is not type(decl[k]):
                out.append(f'{name}.{k}: {v!r} is not a {type(decl[k]).__name__}')
        for k, v in pparams.items():
            if k in decl and k not in NOT_FROM_PLAN and (v != decl[k] or k in IDENTITY) \
                    and mine.get(k, decl[k]) != v:
                out.append(f'{name}.{k}: {mine.get(k, decl[k])!r}, launch_graph sets {v!r}')
    return out


def test_nodes_yaml_agrees_with_the_plan_and_the_defaults() -> None:
    """Check nodes.yaml against the declared defaults and launch_graph's node plan."""
    assert problems(sections()) == []


def test_nodes_yaml_check_can_fail() -> None:
    """Check that sim time, a default, an unknown key and a plan mismatch are all reported."""
    secs = sections()
    secs['*'] = {**secs['*'], 'use_sim_time': True}
    secs['load_feedforward'] = {'window': 0.2, 'no_such': 1}
    secs['plant_simulator'] = {**secs['plant_simulator'], 'clock_every': 1}
    secs['fg_frontal'] = {'joint': 'l_knee'}
    got = '\n'.join(problems(secs))
    for want in ('*: sets use_sim_time', 'load_feedforward.window: 0.2 is the default',
                 'load_feedforward.no_such: not a parameter',
                 'plant_simulator.clock_every: 1 is the default',
                 "fg_frontal.joint: 'l_knee', launch_graph sets 'frontal'"):
        assert want in got


@pytest.mark.ros
def test_rcl_reads_nodes_yaml_in_a_namespace(rclpy_context) -> None:
    """Check that rcl gives a namespaced servo its /** and /**/servo_frontal parameters."""
    from rclpy.node import Node

    node = Node('joint_servo', context=rclpy_context,
                cli_args=['--ros-args', '--params-file', str(NODES_YAML),
                          '-r', '__node:=servo_frontal', '-r', '__ns:=/biped'],
                automatically_declare_parameters_from_overrides=True)
    try:
        assert node.get_fully_qualified_name() == '/biped/servo_frontal'
        assert node.get_parameter('joint').value == 'frontal'
        assert node.get_parameter('synergy_file').value == sections()['*']['synergy_file']
        assert node.get_parameter('use_sim_time').value is False
    finally:
        node.destroy_node()


def test_readme_names_every_node() -> None:
    """Check that the README's node-by-node section names every node and its executable."""
    text = (REPO / 'README.md').read_text()
    start = text.index('## Node by node')
    section = text[start:text.index('\n## ', start + 1)]
    for name, (mod, _) in {**plan(), **optional_nodes()}.items():
        assert f'`{mod}`' in section, mod
        if name.startswith(('fg_', 'servo_')):
            assert name.split('_')[0] + '_<joint>' in section and name.split('_', 1)[1] \
                in section, name
        else:
            assert f'`{name}`' in section, name
    for what in ('working directory', 'synthesize_gait', 'nodes.yaml', 'launch_graph'):
        assert what in section, what
