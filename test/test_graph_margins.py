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

"""The shipped graph of Fig. 18 at the closed-loop issue's margins: delay, rate, model error."""

import numpy as np
import pytest

from biped_control.run.graph_config import load_graph_config
from biped_control.run.launch_graph import run_composed
from biped_control.run.recording import read_run, tracking
from biped_control.synthesis.synergy import Synergy

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _cfg(level_file, tmp_path, **kw):
    cfg = load_graph_config(None)
    cfg.update(synergy_file=str(level_file), out=str(tmp_path), **kw)
    return cfg


def test_the_whole_fig18_at_200_hz_with_5_ms_of_delay(level_file, tmp_path):
    """The shipped graph (transducer block, compensator) at 200 Hz, sensors 5 ms late: 5 s.

    (60 s of each, and of 500 Hz with 5 ms: docs/benchmarks.md, "The delay margin".)
    """
    cfg = _cfg(level_file, tmp_path, duration=5.0, control_period=0.005, sensor_delay=0.005)
    assert cfg['compensation'] == 'transducer'
    res = run_composed(cfg, log=lambda *a: None, bag_path=tmp_path / 'bag')
    run = read_run(tmp_path / 'bag')
    assert res['ticks'] == 1000 and not res['fallen'] and res['rejected_messages'] == 0
    rms = tracking(run, Synergy.load(level_file))['rms_deg']
    assert np.all(rms < 2.5), rms
    assert run['base'][-1, 0] - run['base'][0, 0] > 2.5


def test_a_lighter_plant_walks_with_the_load_estimate(level_file, tmp_path):
    """plant_mass_scale 0.9: the model's loads lift the feet off the ground; the estimate not.

    K_j of the model's loads, then of the load estimate, 5 s each, recorded: without the
    estimate some ticks have no ground force and the centre of pressure misses the ZMP law by
    centimetres (p95), with it none and the CoP stays within the must-hold's 3 cm (60 s of
    each, ±5 and ±10 %: docs/bench/closed_loop.md, the reference loop).
    """
    from biped_control.plant.model import BipedModel
    from biped_control.run.recording import zmp_tracking
    cfg = dict(duration=5.0, plant_mass_scale=0.9)
    base, bm = Synergy.load(level_file), BipedModel()
    z = {}
    for name, extra in (('off', {}), ('on', {'load_estimate': 0.3})):
        res = run_composed(_cfg(level_file, tmp_path / name, **cfg, **extra),
                           log=lambda *a: None, bag_path=tmp_path / name / 'bag')
        assert not res['fallen'] and res['rejected_messages'] == 0
        z[name] = zmp_tracking(read_run(tmp_path / name / 'bag'), base, bm)
    assert z['off']['ticks_without_support'] > 0 and z['off']['p95'] > 0.05, z['off']
    assert z['on']['ticks_without_support'] == 0 and z['on']['p95'] < 0.03, z['on']
