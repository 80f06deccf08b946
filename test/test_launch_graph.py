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
    """The default file loads; the plan: plant, feedforward, a generator and a servo per drive."""
    cfg = load_graph_config(None)
    plan = node_plan(cfg)
    names = [n for _, _, n, _ in plan]
    assert names[0] == 'plant_simulator' and 'load_feedforward' in names
    for j in COORDS:
        assert f'fg_{j}' in names and f'servo_{j}' in names
    servo = dict((n, p) for _, _, n, p in plan)['servo_l_knee']
    assert servo['use_sim_time'] is False and servo['joint'] == 'l_knee'


@pytest.mark.parametrize('key, value, match', [
    ('mode', 'threads', 'graph.mode'),
    ('timing', 'fast', 'graph.timing'),
    ('control_period', -1.0, 'graph.control_period'),
    ('feedforward', 'yes', 'graph.feedforward'),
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
