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

"""The synergy file: light to load, and tied to the biped it was synthesized for."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from biped_control.run.launch_graph import main
from biped_control.plant.model import BipedModel
from biped_control.params import default_config_path, fingerprint
from biped_control.synergy_file import FORMAT_VERSION, Synergy


def test_loading_needs_neither_the_solver_nor_scipy(synergy_file):
    """A fresh interpreter loads and plays a synergy without importing scipy or the solver."""
    code = ('import sys; from biped_control.synergy_file import Synergy; '
            f's = Synergy.load({str(synergy_file)!r}); s.evaluate(0.3, 2); '
            "bad = [m for m in ('scipy', 'biped_control.synthesis.synergy', "
            "'biped_control.synthesis.zmp') "
            'if m in sys.modules]; print(bad); sys.exit(1 if bad else 0)')
    r = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def _with_meta(syn, path, **changes):
    meta = dict(syn.meta, **changes)
    out = Synergy(meta, *(getattr(syn, k) for k in Synergy.ARRAYS))
    out.save(path)
    return path


def test_the_synergy_records_its_biped_and_refuses_another(synergy_file):
    """meta['biped'] is the model's fingerprint; a heavier or longer-footed biped is refused."""
    syn = Synergy.load(synergy_file)
    params = BipedModel().params
    assert syn.meta['biped']['fingerprint'] == fingerprint(params)
    assert syn.meta['biped']['mass'] == params.body_mass
    syn.check_biped(params)
    for change in ({'body_mass': params.body_mass * 1.1}, {'foot_length': 0.3}):
        other = dataclasses.replace(params, **change)
        assert fingerprint(other) != fingerprint(params)
        with pytest.raises(ValueError, match='synthesize it for this biped'):
            syn.check_biped(other, 'the plant')
    # where the file was read from is not part of the mechanism
    assert fingerprint(dataclasses.replace(params, source='elsewhere.yaml')) == \
        fingerprint(params)


def test_an_older_format_is_refused_with_the_remedy(synergy_file, tmp_path):
    """A format-2 file (no biped recorded) is refused, saying to synthesize it again."""
    syn = Synergy.load(synergy_file)
    p = _with_meta(syn, tmp_path / 'old.npz', format_version=FORMAT_VERSION - 1)
    with pytest.raises(ValueError, match='synthesize it again'):
        Synergy.load(p)


def test_the_launcher_refuses_a_synergy_of_another_biped(synergy_file, tmp_path, capsys):
    """launch_graph names graph.synergy_file and exits 2 before it starts a node."""
    syn = Synergy.load(synergy_file)
    p = _with_meta(syn, tmp_path / 'other.npz',
                   biped=dict(syn.meta['biped'], fingerprint='0123456789abcdef'))
    data = yaml.safe_load(default_config_path('graph.yaml').read_text())
    data['graph'].update(synergy_file=str(p), out=str(tmp_path / 'runs'), synergy_library=[])
    data['graph'].pop('gait_change', None)
    cfg = tmp_path / 'graph.yaml'
    cfg.write_text(yaml.safe_dump(data))
    assert main(['--config', str(cfg)]) == 2
    err = capsys.readouterr().err
    assert 'graph.synergy_file' in err and '0123456789abcdef' in err
    assert 'Traceback' not in err
    assert not (tmp_path / 'runs').exists() or not any((tmp_path / 'runs').iterdir())


def test_the_plant_and_transducer_nodes_refuse_it(synergy_file, tmp_path, rclpy_context):
    """The plant simulator and the transducer block raise ValueError naming the biped."""
    from rclpy.parameter import Parameter

    from biped_control.nodes.plant_simulator import PlantSimulator
    from biped_control.nodes.transducer_feedback import TransducerFeedback
    syn = Synergy.load(synergy_file)
    p = _with_meta(syn, tmp_path / 'other.npz',
                   biped=dict(syn.meta['biped'], fingerprint='0123456789abcdef'))
    for cls in (PlantSimulator, TransducerFeedback):
        with pytest.raises(ValueError, match='0123456789abcdef'):
            cls(context=rclpy_context,
                parameter_overrides=[Parameter('synergy_file', value=str(p))])


def test_meta_is_json(synergy_file):
    """The recorded biped is plain JSON (readable without the package)."""
    with np.load(synergy_file) as z:
        meta = json.loads(str(z['meta']))
    assert set(meta['biped']) == {'fingerprint', 'mass', 'height', 'source'}
