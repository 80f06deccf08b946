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


"""Unit tests of biped_control.params (the parameter file) and biped_control.plant.model (MJCF)."""

from __future__ import annotations

import copy
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from biped_control.plant.model import BipedModel, COORDS, ROLL_JOINTS
from biped_control.params import ConfigError, default_config_path, load_params, load_yaml

PAIRED = ('foot', 'shank', 'thigh', 'upper_arm', 'forearm', 'hand')


@pytest.fixture(scope='module')
def raw() -> dict:
    """Return the default parameter file as parsed YAML."""
    return load_yaml(default_config_path())


@pytest.fixture(scope='module')
def bm() -> BipedModel:
    """Return the biped model built from the default parameter file."""
    return BipedModel()


def test_default_file_loads() -> None:
    """Check that config/biped.yaml loads and has the body of the paper's reference subject."""
    p = load_params()
    assert p.source == str(default_config_path())
    assert p.body_mass == pytest.approx(70.0)
    total = sum(s.mass for s in p.segments.values()) + sum(p.segments[n].mass for n in PAIRED)
    assert total == pytest.approx(70.0, rel=1e-3)
    # hip joint above the sole: about 0.53 of the body height (Drillis & Contini, Winter Fig. 4.1)
    assert 0.4 * p.height < p.leg_length < 0.6 * p.height
    assert 0.50 < (p.leg_length + p.ankle_height) / p.height < 0.56
    for seg in p.segments.values():
        assert seg.mass > 0 and seg.length > 0 and 0 <= seg.cm_from_origin <= seg.length
        assert np.all(seg.inertia > 0)
    for lo, hi in p.joint_ranges.values():
        assert -np.pi < lo < hi < np.pi
    assert p.transducers.points().shape == (3, 2)


def _set(d: dict, dotted: str, value: object) -> None:
    *head, last = dotted.split('.')
    for k in head:
        d = d[k]
    d[last] = value


def _delete(d: dict, dotted: str) -> None:
    *head, last = dotted.split('.')
    for k in head:
        d = d[k]
    del d[last]


#: (key to set, bad value, key the message must name, reason the message must give)
BAD_VALUES = [
    ('segments.thigh.mass_pct', -1, 'segments.thigh.mass_pct', 'must be > 0.0'),
    ('segments.thigh.mass_pct', 50.0, 'segments: mass_pct', 'sum to'),  # total is not 100 %
    ('body.height', 'tall', 'body.height', 'must be a number'),
    ('body.mass', True, 'body.mass', 'must be a number'),
    ('segments.foot.r_pct', [25.7, 24.5], 'segments.foot.r_pct', 'must have 3 entries'),
    ('segments.foot.r_pct', [25.7, 'x', 12.4], 'segments.foot.r_pct[1]', 'must be a number'),
    ('contact.solimp', 0.9, 'contact.solimp', 'must be a list'),
    ('contact.cone', 'conic', 'contact.cone', 'must be one of elliptic, pyramidal'),
    ('contact.impratio', 0.5, 'contact.impratio', 'must be >= 1.0'),
    ('joints.knee.range', [120.0, 0.0], 'joints.knee.range', 'lower bound must be below'),
    ('simulation.timestep', float('nan'), 'simulation.timestep', 'must be finite'),
    ('geometry', [1, 2], 'geometry', 'must be a mapping'),
]


@pytest.mark.parametrize('key, value, named, why', BAD_VALUES,
                         ids=[f'{k}={v!r}' for k, v, _, _ in BAD_VALUES])
def test_bad_value_names_the_key(raw: dict, tmp_path: Path, key: str, value: object,
                                 named: str, why: str) -> None:
    """Check that a wrong value fails at load with a message naming the key and the reason."""
    data = copy.deepcopy(raw)
    _set(data, key, value)
    f = tmp_path / 'bad.yaml'
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError) as exc:
        load_params(f)
    msg = str(exc.value)
    assert msg.startswith(f'{f}: {named}'), msg
    assert why in msg, msg


@pytest.mark.parametrize('key', ['body.mass', 'segments.shank', 'segments.hand.r_pct',
                                 'transducers.d1', 'contact', 'simulation.gravity'])
def test_missing_key_is_named(raw: dict, tmp_path: Path, key: str) -> None:
    """Check that a missing key fails at load with a message naming it."""
    data = copy.deepcopy(raw)
    _delete(data, key)
    f = tmp_path / 'missing.yaml'
    f.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match=f'{key}: missing key'):
        load_params(f)


@pytest.mark.parametrize('text, why', [
    ('body: {mass: 70.0\nsegments: [', 'not valid YAML'),
    ('- body\n- segments\n', 'top level must be a mapping, got list'),
    ('just a string\n', 'top level must be a mapping, got str'),
    ('', 'top level must be a mapping, got NoneType'),
], ids=['malformed', 'list', 'scalar', 'empty'])
def test_unreadable_file_fails_at_load(tmp_path: Path, text: str, why: str) -> None:
    """Check that malformed YAML or a non-mapping top level raises ConfigError naming the file."""
    f = tmp_path / 'bad.yaml'
    f.write_text(text)
    with pytest.raises(ConfigError) as exc:
        load_params(f)
    assert str(exc.value).startswith(f'{f}: ') and why in str(exc.value), str(exc.value)


def test_missing_file_fails_at_load(tmp_path: Path) -> None:
    """Check that a file that does not exist raises ConfigError, not OSError."""
    with pytest.raises(ConfigError, match='cannot read file'):
        load_params(tmp_path / 'nowhere.yaml')


def test_model_actuators_and_sensors(bm: BipedModel) -> None:
    """Check the 8 actuators (named as COORDS; frontal drives l_hip_roll) and the sensors."""
    m = bm.model
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
    assert names == list(COORDS)
    for i, name in enumerate(names):
        assert m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
        joint = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, m.actuator_trnid[i, 0])
        assert joint == ('l_hip_roll' if name == 'frontal' else name)
    types = list(m.sensor_type)
    assert types.count(mujoco.mjtSensor.mjSENS_TOUCH) == 6
    assert types.count(mujoco.mjtSensor.mjSENS_GYRO) == 1
    assert types.count(mujoco.mjtSensor.mjSENS_ACCELEROMETER) == 1
    assert m.neq == len(ROLL_JOINTS) - 1       # the frontal parallelogram
    assert bm.total_mass == pytest.approx(70.0, rel=1e-3)
    assert bm.analysis.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONSTRAINT


def test_model_stands_on_its_soles(bm: BipedModel) -> None:
    """Check that with the default pelvis height and all joints zero the soles touch z = 0."""
    m, p = bm.model, bm.params
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    bm.set_coords(d.qpos, np.zeros(len(COORDS)))
    mujoco.mj_forward(m, d)
    assert d.qpos[2] == pytest.approx(p.leg_length + p.ankle_height)
    for sd, y in (('l', 1.0), ('r', -1.0)):
        sole = d.site_xpos[bm.sole_site[sd]]
        assert sole[2] == pytest.approx(0.0, abs=1e-9)
        assert sole[1] == pytest.approx(y * p.hip_width / 2)
        assert sole[0] == pytest.approx(p.transducers.n_ahead_of_ankle)
        for nm in 'ABC':  # the transducer spheres rest on the ground
            pad = d.geom_xpos[bm.pad_geom[(sd, nm)]]
            assert pad[2] == pytest.approx(p.transducers.radius, abs=1e-9)
    assert np.all(np.isfinite(d.qacc))


def test_coords_round_trip(bm: BipedModel) -> None:
    """Check that set_coords and get_coords are inverse and theta sets all four roll joints."""
    q = bm.model.qpos0.copy()
    c = np.linspace(0.05, 0.4, len(COORDS))
    bm.set_coords(q, c)
    np.testing.assert_allclose(bm.get_coords(q), c)
    for r in ROLL_JOINTS:
        assert q[bm.qadr[r]] == c[-1]
