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

"""The MuJoCo plant core (plant.simulation): reset, contacts, sensors, push, determinism."""

import math

import numpy as np
import pytest

from biped_control.plant.model import BipedModel, COORDS
from biped_control.plant.simulation import Plant, TRANSDUCER_ORDER
from biped_control.synthesis.synergy import Synergy

G = 9.81


@pytest.fixture(scope='module')
def bm():
    """Return the default biped."""
    return BipedModel()


def _standing_synergy(stride_x: float = 0.5) -> Synergy:
    """Return a synthetic 'synergy' that stands still in the zero pose (no synthesis needed).

    The left foot is the anchor in the first half period, the right one (placed ``stride_x``
    ahead) in the second, so that the footprints advance by ``2 stride_x`` per period.
    """
    n = 20
    t = np.arange(n) / n
    z8, z10 = np.zeros((n, 8)), np.zeros((n, 10))
    anchor = (t >= 0.5).astype(int)
    anchor_pos = np.where(anchor[:, None] == 0, [0.0, 0.08, 0.0], [stride_x, -0.08, 0.0])
    return Synergy(meta={'T': 1.0}, t=t, phi=z8, dphi=z8, ddphi=z8, beta=z10, dbeta=z10,
                   ddbeta=z10, zmp=np.zeros((n, 3)), zmp_model=np.zeros((n, 3)), anchor=anchor,
                   anchor_pos=anchor_pos, alpha=np.ones(n), loads=z8,
                   A=np.zeros((n, 8, 10)), B=np.zeros((2, 10, 10)),
                   contact=np.zeros((n, 2), dtype=int), ddphi_end=np.zeros((2, 8)))


def test_standing_pads_loaded_and_carry_the_weight(bm):
    """Standing upright: all six pads touch and load, and they carry m g within 5 %."""
    pl = Plant(bm)
    dz = pl.reset_standing()
    assert 0.0 < dz < 1e-3
    for _ in range(2):
        f = pl.transducer_forces()
        assert f.shape == (6,) and np.all(f > 10.0), f
        assert abs(f.sum() - bm.total_mass * G) < 0.05 * bm.total_mass * G
        # the spheres touch the ground (sub-millimetre penetration), the soles stay level
        assert np.all(np.abs(pl.pad_positions()[:, 2]) < 1e-3)
        pl.step(np.zeros(8), 100)


def test_touch_sensors_agree_with_contact_forces(bm):
    """The touch sensors equal the summed mj_contactForce z components for a standing biped."""
    pl = Plant(bm)
    pose = np.zeros(8)
    pose[COORDS.index('l_knee')] = pose[COORDS.index('r_knee')] = 0.2
    pl.reset_standing(pose)
    pl.step(np.zeros(8), 20)
    touch, exact = pl.transducer_forces(), pl.transducer_forces_exact()
    assert np.all(exact > 1.0)
    np.testing.assert_allclose(touch, exact, rtol=1e-6, atol=1e-6)


def test_reset_from_synergy_puts_the_anchor_on_its_footprint(bm):
    """The anchor's sole point sits on anchor_pos (plus whole strides); joints follow phi(t)."""
    syn = _standing_synergy(0.5)
    pl = Plant(bm)
    for t, side, x in ((0.2, 'l', 0.0), (0.7, 'r', 0.5), (2.3, 'l', 2.0), (3.9, 'r', 3.5)):
        info = pl.reset_from_synergy(syn, t)
        assert info['anchor'] == side
        pos, R = pl.sole_pose(side)
        assert abs(pos[0] - x) < 1e-9 and abs(abs(pos[1]) - 0.08) < 1e-9
        assert -1e-3 < pos[2] <= 0.0
        np.testing.assert_allclose(R, np.eye(3), atol=1e-9)
        q, dq = pl.joint_state()
        np.testing.assert_allclose(q, syn.evaluate(t), atol=1e-12)
        np.testing.assert_allclose(dq, 0.0, atol=1e-12)
        assert pl.time == 0.0
        f = pl.transducer_forces()
        assert np.all(f > 10.0)
        assert abs(f.sum() - bm.total_mass * G) < 0.05 * bm.total_mass * G


def test_zmp_is_the_centre_of_pressure(bm):
    """The measured ZMP is the force-weighted pad position; NaN without support."""
    pl = Plant(bm)
    pl.reset_standing(anchor_pos=(0.0, 0.08, 0.0))
    f = pl.transducer_forces()
    p = pl.zmp()
    np.testing.assert_allclose(p, f @ pl.pad_positions() / f.sum(), atol=1e-12)
    assert abs(p[1]) < 1e-6            # symmetric stance: midway between the feet
    assert -0.1 < p[0] < 0.05          # under the feet (N at x = 0)
    pl.reset_standing(anchor_pos=(0.0, 0.08, 0.5))     # in the air: no contact
    assert pl.transducer_forces().sum() == 0.0
    assert np.all(np.isnan(pl.zmp()))


def test_imu_at_rest(bm):
    """Standing still: no rotation rate, the accelerometer reads +g up, the trunk is upright."""
    pl = Plant(bm)
    pl.reset_standing()
    pl.step(np.zeros(8), 50)
    gyro, acc, quat = pl.imu()
    assert np.linalg.norm(gyro) < 0.05
    assert abs(acc[2] - G) < 0.3 and np.linalg.norm(acc[:2]) < 0.3
    assert abs(abs(quat[0]) - 1.0) < 1e-3
    assert not pl.fallen()


def test_push_moves_the_body_and_expires(bm):
    """A push accelerates the pelvis along the force and is removed after its duration."""
    def run(force):
        pl = Plant(bm)
        pl.reset_standing()
        pl.push('pelvis', force, 0.05)
        pl.step(np.zeros(8), 10)
        active = np.array(pl.data.xfrc_applied[bm.body['pelvis']])
        pl.step(np.zeros(8), 90)
        return pl.base_pose()[0], active, np.array(pl.data.xfrc_applied)

    ref, _, _ = run((0.0, 0.0, 0.0))
    pos, active, after = run((0.0, 300.0, 0.0))
    assert active[1] == 300.0 and not after.any()    # on for 50 steps (0.05 s), then removed
    assert pos[1] - ref[1] > 2e-3                     # moved to the left (+y)
    assert abs(pos[0] - ref[0]) < 0.5 * (pos[1] - ref[1])
    with pytest.raises(ValueError):
        Plant(bm).push('no_such_body', (1.0, 0.0, 0.0), 0.1)


def test_deterministic(bm):
    """The same inputs give bit-identical trajectories (fresh plants, varying torques)."""
    def run():
        rng = np.random.default_rng(7)
        pl = Plant(bm)
        pl.reset_standing()
        out = []
        for k in range(60):
            if k == 20:
                pl.push('trunk', (40.0, -20.0, 0.0), 0.01)
            pl.step(rng.normal(0.0, 5.0, 8), 2)
            out.append(np.concatenate([pl.data.qpos, pl.data.qvel, pl.transducer_forces()]))
        return np.array(out)

    a, b = run(), run()
    assert np.array_equal(a, b)


def test_fallen_detection(bm):
    """Fallen: the trunk tilted by more than 45 degrees or the pelvis too low."""
    pl = Plant(bm)
    pl.reset_standing()
    assert not pl.fallen()
    qpos, qvel = np.array(pl.data.qpos), np.array(pl.data.qvel)
    a = math.radians(50.0)
    qpos[3:7] = (math.cos(a / 2), 0.0, math.sin(a / 2), 0.0)     # pitched 50 deg
    pl.set_state(qpos, qvel)
    assert pl.fallen() and pl.trunk_tilt() > math.radians(45.0)
    qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    qpos[2] = 0.3
    pl.set_state(qpos, qvel)
    assert pl.fallen()


def test_rigid_parallelogram_keeps_the_model_untouched(bm):
    """The stiff parallelogram lives on a private model copy; False simulates bm.model."""
    solref = np.array(bm.model.eq_solref)
    stiff = Plant(bm)
    assert stiff.model is not bm.model
    assert np.all(stiff.model.eq_solref[:, 0] == 2.0 * bm.model.opt.timestep)
    np.testing.assert_array_equal(bm.model.eq_solref, solref)
    assert Plant(bm, rigid_parallelogram=False).model is bm.model


def test_step_checks_its_input(bm):
    """Wrong torque vectors are rejected with a ValueError."""
    pl = Plant(bm)
    with pytest.raises(ValueError):
        pl.step(np.zeros(7))
    with pytest.raises(ValueError):
        pl.step(np.full(8, np.nan))
    assert TRANSDUCER_ORDER == ('l_A', 'l_B', 'l_C', 'r_A', 'r_B', 'r_C')
