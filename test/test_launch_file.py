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

"""launch/graph.launch.py starts launch_graph's node plan: executables, names, parameters.

launch and launch_ros are not on the package index: these tests skip where they cannot be
imported (build them from the Jazzy sources to run them).  The launch description is
evaluated as ``ros2 launch`` would (the OpaqueFunction, then each Node's substitutions), and
each node's name and the parameter file launch_ros writes for it are compared with
``graph_config.node_plan`` for the same graph file.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
import yaml

from biped_control.run.graph_config import load_graph_config, node_plan

launch = pytest.importorskip('launch')
launch_ros = pytest.importorskip('launch_ros')

REPO = Path(__file__).resolve().parents[1]
LAUNCH_FILE = REPO / 'launch' / 'graph.launch.py'


def load_launch_module():
    """Import launch/graph.launch.py as a module (its name has dots)."""
    spec = importlib.util.spec_from_file_location('graph_launch', LAUNCH_FILE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def evaluate(config: Path | None, namespace: str | None = None) -> list:
    """Return the actions the launch description yields for ``config`` (and a namespace)."""
    from launch import LaunchContext
    from launch.actions import DeclareLaunchArgument, OpaqueFunction

    ld = load_launch_module().generate_launch_description()
    ctx = LaunchContext()
    if namespace:
        ctx.launch_configurations['ros_namespace'] = namespace
    args = [e for e in ld.entities if isinstance(e, DeclareLaunchArgument)]
    assert [a.name for a in args] == ['config']
    ctx.launch_configurations['config'] = str(config) if config else ''
    (opaque,) = [e for e in ld.entities if isinstance(e, OpaqueFunction)]
    return opaque.execute(ctx), ctx


def launched_nodes(config: Path | None, namespace: str | None = None) -> list[tuple]:
    """Return [(executable, full node name, parameters as the node gets them, arguments)]."""
    from launch.utilities import normalize_to_list_of_substitutions, perform_substitutions
    from launch_ros.actions import Node

    actions, ctx = evaluate(config, namespace)
    out = []
    for a in actions:
        if not isinstance(a, Node):
            continue
        a._perform_substitutions(ctx)
        params = {}
        for arg, is_file in a._Node__expanded_parameter_arguments or []:
            assert is_file
            for body in yaml.safe_load(Path(arg).read_text()).values():
                params.update(body['ros__parameters'])
            Path(arg).unlink()                   # launch_ros leaves its temporary files
        name = a.node_name.replace(Node.UNSPECIFIED_NODE_NAMESPACE, '') \
            if a._Node__node_name is not None else None       # root namespace: no prefix
        args = [perform_substitutions(ctx, normalize_to_list_of_substitutions(x))
                for x in a._Node__arguments or []]
        assert a.node_package == 'biped_control'
        out.append((a.node_executable, name, params, args))
    return out


def graph_file(tmp_path: Path, **over) -> Path:
    """Write config/graph.yaml with ``over`` replaced; return its path."""
    data = yaml.safe_load((REPO / 'config' / 'graph.yaml').read_text())
    data['graph'].update(over)
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def expected(path: Path | None) -> list[tuple]:
    """Return launch_graph's plan for a graph file as (executable, /name, parameters)."""
    cfg = load_graph_config(str(path) if path else None)
    return [(mod, '/' + name, params) for mod, _, name, params in node_plan(cfg)]


def test_default_graph_is_the_node_plan() -> None:
    """Check the default graph file: the plan's nodes, and the recorder of ``bag: true``."""
    got = launched_nodes(None)
    want = expected(None)
    assert [(e, n) for e, n, _, _ in got[:len(want)]] == [(e, n) for e, n, _ in want]
    for (exe, name, params, _), (_, _, plan_params) in zip(got, want):
        extra = {'exit_when_done': True} if exe == 'plant_simulator' else {}
        assert params == {**plan_params, **extra}, name
    (scenario,) = got[len(want):]                       # config/graph.yaml has bag: true
    assert scenario[:3] == ('graph_scenario', None, {})
    assert scenario[3][0] == '--bag' and scenario[3][1].endswith('/bag')


def test_compensated_graph_with_push_in_a_namespace(tmp_path: Path) -> None:
    """Check a graph with the compensator, a push and no bag, pushed into a namespace."""
    path = graph_file(tmp_path, compensation='auto', bag=False,
                      push={'t': 1.0, 'body': 'trunk', 'force': [50.0, 0.0, 0.0]})
    got = launched_nodes(path, namespace='/biped')
    want = expected(path)
    assert {'transducer_feedback', 'compensator'} <= {e for e, *_ in want}
    assert [(e, n) for e, n, _, _ in got[:-1]] == [(e, '/biped' + n) for e, n, _ in want]
    for (exe, name, params, _), (_, _, plan_params) in zip(got, want):
        assert {k: v for k, v in params.items() if k != 'exit_when_done'} == plan_params
    assert got[0][2]['start_push_publishers'] == 1          # the scenario's push publisher
    assert got[-1][0] == 'graph_scenario' and got[-1][3] == ['--config', str(path.resolve())]


def test_no_scenario_without_events_or_bag(tmp_path: Path) -> None:
    """Check that a graph without push, gait change and bag starts only the node plan."""
    path = graph_file(tmp_path, bag=False)
    got = launched_nodes(path)
    assert [e for e, *_ in got] == [e for e, *_ in expected(path)]


def test_every_executable_is_a_console_script() -> None:
    """Check that each executable the launch file starts is a console script of setup.py."""
    from test_colcon_build import SCRIPTS
    exes = {e for e, *_ in launched_nodes(None)}
    assert exes <= set(SCRIPTS), exes - set(SCRIPTS)
