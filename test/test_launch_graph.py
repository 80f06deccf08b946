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

"""launch_graph: the graph file and the node plan (no ROS needed)."""

import pytest
import yaml

from biped_control.run.graph_config import load_graph_config, node_plan
from biped_control.run.launch_graph import main
from biped_control.plant.model import COORDS
from biped_control.params import ConfigError, default_config_path


def test_default_graph_file_and_plan():
    """The default file loads; the plan: plant, feedforward, a generator per drive, the bank.

    With ``servo_bank: false`` a servo per drive instead; the plant then expects 8 command
    publishers and 8 joint-state readers besides the feedback blocks, with the bank one.
    The program publishers' windows are staggered over the publish period.
    """
    cfg = load_graph_config(None)
    assert cfg['servo_bank'] is True
    plan = node_plan(cfg)
    names = [n for _, _, n, _ in plan]
    assert names[0] == 'plant_simulator' and 'load_feedforward' in names
    params = dict((n, p) for _, _, n, p in plan)
    for j in COORDS:
        assert f'fg_{j}' in names and f'servo_{j}' not in names
    bank = params['servo_bank']
    assert bank['use_sim_time'] is False and bank['joints'].split(',') == list(COORDS)
    assert params['plant_simulator']['command_publishers'] == 1
    offsets = [params['load_feedforward']['publish_offset']] + [
        params[f'fg_{j}']['publish_offset'] for j in COORDS]
    assert offsets == sorted(offsets) and offsets[0] == 0.0 and max(offsets) < 0.1
    assert len(set(offsets)) == 5          # on five of the /clock messages of a period
    per_drive = {n: p for _, _, n, p in node_plan({**cfg, 'servo_bank': False})}
    assert per_drive['servo_l_knee']['joint'] == 'l_knee' and 'servo_bank' not in per_drive
    assert per_drive['plant_simulator']['command_publishers'] == 8
    assert per_drive['plant_simulator']['start_state_subscribers'] \
        == params['plant_simulator']['start_state_subscribers'] + 7


def test_the_niceness_of_each_node_and_the_real_time_keys(level_file):
    """background_nice: the program publishers at n, the feedback blocks at n/2 in real time.

    In lock-step the servos wait for the compensating moment, so the feedback blocks stay at
    0 there.  pipeline needs a sensor delay of a tick; command_hold is one of two holds.
    """
    from biped_control.run.graph_config import check_graph
    from biped_control.run.launch_graph import niceness
    cfg = {**load_graph_config(None), 'synergy_file': str(level_file)}
    n = cfg['background_nice']
    assert n >= 2
    rt = {**cfg, 'timing': 'realtime'}
    for mod, lock, real in (('function_generator', n, n), ('load_feedforward', n, n),
                            ('transducer_feedback', 0, n // 2), ('compensator', 0, n // 2),
                            ('joint_servo', 0, 0), ('plant_simulator', 0, 0)):
        assert (niceness(mod, cfg), niceness(mod, rt)) == (lock, real), mod
    assert cfg['pipeline'] is False and cfg['command_hold'] == 'first_order'
    with pytest.raises(ConfigError, match='pipeline needs graph.sensor_delay'):
        check_graph({**cfg, 'pipeline': True, 'sensor_delay': 0.0})
    plant = node_plan({**cfg, 'pipeline': True, 'sensor_delay': 0.002})[0][3]
    assert plant['pipeline'] is True and plant['command_hold'] == 'first_order'


@pytest.mark.parametrize('key, value, match', [
    ('mode', 'threads', 'graph.mode'),
    ('timing', 'fast', 'graph.timing'),
    ('command_hold', 'second_order', 'graph.command_hold'),
    ('control_period', -1.0, 'graph.control_period'),
    ('feedforward', 'yes', 'graph.feedforward'),
    ('servo_bank', 'yes', 'graph.servo_bank'),
])
def test_bad_graph_file_names_the_key(tmp_path, key, value, match):
    """A bad value fails at load with the key in the message."""
    data = yaml.safe_load(default_config_path('graph.yaml').read_text())
    data['graph'][key] = value
    p = tmp_path / 'graph.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=match):
        load_graph_config(str(p))


def test_missing_synergy_exits_2(tmp_path, capsys):
    """A graph whose synergy file does not exist exits 2 with a hint, no traceback."""
    data = yaml.safe_load(default_config_path('graph.yaml').read_text())
    data['graph']['synergy_file'] = str(tmp_path / 'none.npz')
    data['graph']['out'] = str(tmp_path / 'runs')
    p = tmp_path / 'graph.yaml'
    p.write_text(yaml.safe_dump(data))
    assert main(['--config', str(p)]) == 2
    assert 'synthesize_gait' in capsys.readouterr().err


def test_replanner_in_the_plan_when_enabled(tmp_path):
    """graph.replanner: the node joins the plan; every follower holds the library."""
    from biped_control.run.graph_config import GAIT_FOLLOWERS
    data = yaml.safe_load(default_config_path('graph.yaml').read_text())
    assert data['graph']['replanner'] is None            # off in the shipped graph
    base = node_plan(load_graph_config(None))
    data['graph']['replanner'] = {'library': 'lib/index.json', 'threshold': 0.03,
                                  'return_steps': 3}
    data['graph']['synergy_library'] = ['other.npz']
    p = tmp_path / 'graph.yaml'
    p.write_text(yaml.safe_dump(data))
    cfg = load_graph_config(str(p))
    assert cfg['replanner'] == {'library': 'lib/index.json', 'threshold': 0.03,
                                'return_steps': 3}
    plan = {n: (mod, prm) for mod, _, n, prm in node_plan(cfg)}
    assert len(plan) == len(base) + 1
    mod, prm = plan['synergy_replanner']
    assert mod == 'synergy_replanner' and mod in GAIT_FOLLOWERS
    assert prm['library'] == 'lib/index.json' and prm['threshold'] == 0.03
    assert prm['synergy_library'] == 'other.npz' and prm['use_sim_time'] is False
    for name, (mod, prm) in plan.items():
        if mod in GAIT_FOLLOWERS and mod != 'synergy_replanner':
            assert prm['synergy_library'] == 'other.npz,lib/index.json', name
    # the plant waits for its subscription at the start, never for its answers
    plant = plan['plant_simulator'][1]
    assert plant['start_state_subscribers'] == dict(
        (n, prm) for _, _, n, prm in base)['plant_simulator']['start_state_subscribers'] + 1
    # a list of files is a library too
    data['graph']['replanner'] = {'library': ['a.npz', 'b.npz']}
    p.write_text(yaml.safe_dump(data))
    assert load_graph_config(str(p))['replanner'] == {'library': 'a.npz,b.npz'}


@pytest.mark.parametrize('value, match', [
    ({'threshold': 0.1}, 'graph.replanner.library: missing'),
    ({'library': 'x.json', 'treshold': 0.1}, 'unknown key'),
    ({'library': 'x.json', 'return_steps': 0}, 'graph.replanner.return_steps'),
    ({'library': 'x.json', 'lead': 0.0}, 'graph.replanner.lead'),
    ({'library': 'x.json', 'c0': 0.0, 'c1': 0.0}, 'c0 and c1'),
    ('x.json', 'graph.replanner: must be a mapping'),
])
def test_bad_replanner_names_the_key(tmp_path, value, match):
    """A bad graph.replanner fails at load with the key in the message."""
    data = yaml.safe_load(default_config_path('graph.yaml').read_text())
    data['graph']['replanner'] = value
    p = tmp_path / 'graph.yaml'
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=match):
        load_graph_config(str(p))
