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

"""Unit tests of biped_control.synthesis.gait: the kinematic algorithm (Figs. 2, 4, 5, 6; eq. 46).

The foot checks do not trust the synthesis: they run the joint program through the exact
placement of synthesis.zmp (anchor sole fixed and flat, psi = theta = 0) and look at where
the other foot really is.  Half step k has its anchor on the left for even k; during its double
support [0, t_ds] the other foot is the rear one (heel rising about its toe line B-C), during
[t_ds, T/2] it swings to the next footprint.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

from biped_control.synthesis.gait import (GAIT_KINDS, KinematicProgram, leg_ik, lipm_periodic,
                                          load_gait, ZmpLaw)
from biped_control.plant.model import BipedModel, PROGRAM_JOINTS
from biped_control.params import ConfigError, default_config_path
from biped_control.synthesis.zmp import ZmpDynamics

#: The programs under test: key -> (gait kind, S, T or None for the file's period).
CASES = {
    'level_flat': ('level_flat', 1.0, None),
    'upstairs': ('upstairs', 1.0, None),
    'downstairs': ('downstairs', 1.0, None),
    'level_S0.8': ('level_flat', 0.8, None),
    'level_S1.2': ('level_flat', 1.2, None),
    'level_T2_S0.6': ('level_flat', 0.6, 2.0),
}
KEYS = tuple(CASES)
POS_TOL = 5e-4       # m, a foot that should stand still (0.5 mm)
VEL_TOL = 5e-3       # m/s, "velocity ~0" of a point that should stand still
MARGIN = 5e-3        # m, clearance the swing foot keeps in the middle part of its swing
TOUCH_TOL = 1e-3     # m, allowed contact depth at lift-off and landing (the ends of the swing)
MID_SWING = (0.2, 0.8)   # fraction of the swing in which MARGIN is demanded


def _param(key: str, *marks) -> object:
    """Return a pytest parameter for the program ``key`` with the given marks."""
    return pytest.param(key, id=key, marks=marks)


# ------------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope='module')
def bm() -> BipedModel:
    """Build the biped once for the module."""
    return BipedModel()


@pytest.fixture(scope='module')
def zd(bm: BipedModel) -> ZmpDynamics:
    """Return one ZmpDynamics shared by the tests."""
    return ZmpDynamics(bm)


def _build(bm: BipedModel, key: str) -> KinematicProgram | Exception:
    """Return the program of CASES[key], or the ValueError its synthesis raised."""
    kind, S, T = CASES[key]
    try:
        return KinematicProgram(bm, load_gait(kind), S, T)
    except ValueError as exc:
        return exc


@pytest.fixture(scope='module')
def built(bm: BipedModel):
    """Return a getter of each program of CASES (or its synthesis error), built once."""
    cache: dict = {}

    def get(key: str) -> KinematicProgram | Exception:
        if key not in cache:
            cache[key] = _build(bm, key)
        return cache[key]
    return get


@pytest.fixture(scope='module')
def programs(built):
    """Return a getter of the built programs; a test of a program that does not build fails."""
    def get(key: str) -> KinematicProgram:
        prog = built(key)
        if isinstance(prog, Exception):
            pytest.fail(f'{key}: the program does not build: {prog}')
        return prog
    return get


@pytest.fixture(scope='module')
def stepwise(bm: BipedModel) -> KinematicProgram:
    """Return the level program with the paper's stepwise ZMP law (blend = 0), lateral 1 cm."""
    spec = load_gait('level_flat')
    spec = dataclasses.replace(spec, zmp=dataclasses.replace(spec.zmp, blend=0.0, lateral=0.01))
    return KinematicProgram(bm, spec)


# ------------------------------------------------------------------------------------- helpers
def _place(zd: ZmpDynamics, prog: KinematicProgram, t: float, k: int) -> None:
    """Place the biped at time t with the anchor of half step k fixed at its footprint."""
    q, dq, ddq = prog.legs_all(t)
    c = [np.concatenate([x, [0.0, 0.0]]) for x in (q, dq, ddq)]
    zd.place(c[0], c[1], c[2], 'l' if k % 2 == 0 else 'r', prog.anchor_position(k))


def _foot(bm: BipedModel, zd: ZmpDynamics, side: str) -> tuple:
    """Return the world position and rotation of a foot body after a placement."""
    b = bm.body[f'{side}_foot']
    return zd.data.xpos[b].copy(), zd.data.xmat[b].reshape(3, 3).copy()


def _point_velocity(bm: BipedModel, zd: ZmpDynamics, side: str, p: np.ndarray) -> np.ndarray:
    """Return the world velocity of the world point p fixed to a foot after a placement."""
    jacp = np.zeros((3, zd.m.nv))
    mujoco.mj_jac(zd.m, zd.data, jacp, None, p, bm.body[f'{side}_foot'])
    return jacp @ zd.data.qvel


def _rot_y(a: float) -> np.ndarray:
    """Return the rotation about world +y by a (positive a pitches the toe down)."""
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _toe_line(bm: BipedModel) -> np.ndarray:
    """Return the centres of the pads B and C in the foot frame (the rear foot's pivot)."""
    return bm.foot.pads[1:3].copy()


def _corners(bm: BipedModel, which: str) -> np.ndarray:
    """Return the two heel or toe corners of the sole in the foot frame."""
    fg, w = bm.foot, bm.params.foot_width
    x = fg.heel_x if which == 'heel' else fg.toe_x
    return np.array([[x, w / 2, fg.sole_z], [x, -w / 2, fg.sole_z]])


def _tread_height(prog: KinematicProgram, x: np.ndarray) -> np.ndarray:
    """Return the ground height under x: treads of depth step, edges nosing_ahead past N."""
    L = prog.step
    if prog.rise == 0.0:
        return np.zeros_like(np.asarray(x, dtype=float))
    return prog.rise * np.floor((np.asarray(x) + L - prog.spec.nosing_ahead) / L)


def _rear_side(k: int) -> str:
    """Return the side of the rear (then swing) foot in half step k."""
    return 'r' if k % 2 == 0 else 'l'


def _rear_rho(prog: KinematicProgram, t: float, side: str) -> float:
    """Return the planned toe-down pitch of a foot at time t (right = left half a period on)."""
    return float(prog.left_foot(t if side == 'l' else t + prog.half)[1][0])


# ------------------------------------------------------------------------- 0. the synthesis
@pytest.mark.parametrize('key', KEYS)
def test_every_program_builds_and_keeps_the_feet_pressed_on_the_ground(bm, zd, built, key):
    """Check that the synthesis succeeds and the ground must push (F_z > 0) all along.

    With psi = theta = 0 the required vertical ground force of the placed joint program must
    stay positive: a flat-footed gait cannot pull on the ground.
    """
    prog = built(key)
    if isinstance(prog, Exception):
        pytest.fail(f'{key}: KinematicProgram raised {type(prog).__name__}: {prog}')
    mg = zd.total_mass * bm.params.gravity
    fz = []
    for t in np.linspace(0.0, prog.half, 200, endpoint=False):
        _place(zd, prog, float(t), 0)
        fz.append(zd.ground_wrench()[0][2] / mg)
    assert min(fz) > 0.0, f'F_z / (m g) down to {min(fz):.3f}'
    assert np.all(np.isfinite(prog.refine_history))


# ------------------------------------------------------------------ 1. feet, ranges, continuity
@pytest.mark.parametrize('key', KEYS)
def test_rear_foot_pivots_on_its_toe_line_then_lands_at_the_next_footprint(bm, zd, programs,
                                                                           key):
    """Check the other foot in double support and at landing, from the placed joint program.

    With the anchor of half step k placed at its footprint, the rear foot (the anchor of k-1)
    must pitch toe-down about its sole line under B and C, which stays at the footprint and at
    rest, with the planned heel rise and no roll or yaw; its sole point N must be where that
    rotation puts it (at its footprint, flat, at t = 0).  At t = T/2 the swing foot must stand
    flat and at rest at footprint k+1.
    """
    prog = programs(key)
    line = _toe_line(bm)
    n_foot = bm.foot.nominal
    mid = line.mean(axis=0)
    for k in (0, 1, 2):
        other = _rear_side(k)
        rear = prog.anchor_position(k - 1)
        expect_line = rear + (line - n_foot)
        for tau in np.linspace(0.0, prog.t_ds, 31):
            t = k * prog.half + tau
            _place(zd, prog, t, k)
            x, R = _foot(bm, zd, other)
            rho = _rear_rho(prog, t, other)
            assert 0.0 <= rho <= prog.spec.toe_off + 1e-9
            np.testing.assert_allclose(R, _rot_y(rho), atol=2e-4)
            world_line = x + line @ R.T
            np.testing.assert_allclose(world_line, expect_line, atol=POS_TOL)
            for p in world_line:
                assert np.linalg.norm(_point_velocity(bm, zd, other, p)) < VEL_TOL
            sole = zd.data.site_xpos[bm.sole_site[other]]
            np.testing.assert_allclose(
                sole, rear + mid - n_foot + _rot_y(rho) @ (n_foot - mid), atol=POS_TOL)
            if tau == 0.0:
                np.testing.assert_allclose(sole, rear, atol=POS_TOL)
                np.testing.assert_allclose(R, np.eye(3), atol=1e-3)
        # landing: the end of the swing, still with the anchor of half step k
        _place(zd, prog, (k + 1) * prog.half, k)
        x, R = _foot(bm, zd, other)
        sole = zd.data.site_xpos[bm.sole_site[other]].copy()
        np.testing.assert_allclose(sole, prog.anchor_position(k + 1), atol=POS_TOL)
        np.testing.assert_allclose(R, np.eye(3), atol=1e-3)
        assert np.linalg.norm(_point_velocity(bm, zd, other, sole)) < VEL_TOL


@pytest.mark.parametrize('key', KEYS)
def test_rear_foot_pad_centres_b_c_stay_put(bm, zd, programs, key):
    """Check that the B and C pad centres of the rear foot stay put during double support.

    The pads are spheres touching the ground; a foot that rolls onto them without slipping or
    sinking must turn about their centres.
    """
    prog = programs(key)
    pads = bm.foot.pads[1:]
    worst = 0.0
    for k in (0, 1):
        other = _rear_side(k)
        expect = prog.anchor_position(k - 1) + pads - bm.foot.nominal
        for tau in np.linspace(0.0, prog.t_ds, 31):
            _place(zd, prog, k * prog.half + tau, k)
            x, R = _foot(bm, zd, other)
            worst = max(worst, float(np.max(np.linalg.norm(x + pads @ R.T - expect, axis=1))))
    assert worst < POS_TOL, f'the B/C pad centres move by up to {worst * 1e3:.2f} mm'


def _swing_samples(bm, zd, prog, k: int, n: int = 161):
    """Yield (fraction of the swing, foot position, rotation) of the swing foot of half step k."""
    other = _rear_side(k)
    for s in np.linspace(0.0, 1.0, n):
        tau = prog.t_ds + s * (prog.half - prog.t_ds)
        _place(zd, prog, k * prog.half + tau, k)
        yield (s,) + _foot(bm, zd, other)


class _Clearance:
    """Collect the worst clearance of each kind of point over a swing, then judge them all.

    The swing foot must keep ``MARGIN`` in the middle of its swing (``MID_SWING``) and may touch
    by at most ``TOUCH_TOL`` at its ends (lift-off and landing).
    """

    def __init__(self, prog: KinematicProgram):
        """Start an empty record for ``prog``."""
        self.prog = prog
        self.worst: dict = {}

    def add(self, s: float, clearance: float, what: str) -> None:
        """Record one clearance (m) at swing fraction s."""
        mid = MID_SWING[0] <= s <= MID_SWING[1]
        need = MARGIN if mid else -TOUCH_TOL
        key = (what, need)
        if key not in self.worst or clearance - need < self.worst[key][0] - need:
            self.worst[key] = (clearance, s)

    def check(self) -> None:
        """Assert that no recorded clearance is below what its part of the swing demands."""
        bad = [f'{what}: {c * 1e3:.2f} mm < {need * 1e3:.1f} mm at swing fraction {s:.3f}'
               for (what, need), (c, s) in sorted(self.worst.items()) if c < need]
        assert not bad, f'{self.prog.spec.kind} S={self.prog.S}: ' + '; '.join(bad)


def _nosings(prog, k: int) -> list:
    """Return the (x, z) of the stair nosings the swing of half step k passes over."""
    if prog.rise == 0.0:
        return []
    out = []
    for j in (k - 1, k):
        xe = prog.anchor_position(j)[0] + prog.spec.nosing_ahead
        out.append((xe, max(j, j + 1) * prog.rise))
    return out


@pytest.mark.parametrize('key', [_param(k) for k in KEYS])
def test_swing_pads_and_heel_clear_the_ground_or_stairs(bm, zd, programs, key):
    """Check that the swing foot's pads and heel corners clear the ground or the stair profile.

    Treads of depth = step length centred on the footprints, rise = spec.rise.  Every pad
    sphere and both heel corners stay above the tread under them; on stairs every pad sphere
    also stays clear of each nosing it passes (distance from its centre to the nosing edge).
    """
    prog = programs(key)
    r = bm.params.transducers.radius
    pads, heel = bm.foot.pads, _corners(bm, 'heel')
    rec = _Clearance(prog)
    for k in (0, 1):
        nosings = _nosings(prog, k)
        for s, x, R in _swing_samples(bm, zd, prog, k):
            pc = x + pads @ R.T
            hc = x + heel @ R.T
            rec.add(s, float(np.min(pc[:, 2] - r - _tread_height(prog, pc[:, 0]))), 'pad')
            rec.add(s, float(np.min(hc[:, 2] - _tread_height(prog, hc[:, 0]))), 'heel corner')
            for xe, ze in nosings:
                d = np.hypot(pc[:, 0] - xe, pc[:, 2] - ze) - r
                rec.add(s, float(np.min(d)), 'pad to nosing')
    rec.check()


@pytest.mark.parametrize('key', KEYS)
def test_swing_sole_toe_clears_the_ground_or_stairs(bm, zd, programs, key):
    """Check that the front of the rigid sole clears the treads and every nosing.

    The toes flex at the line B-C (the metatarsal heads, where the rear foot pivots at toe
    off); the rigid sole ends there, and the model has no contact geometry in front of it.
    """
    prog = programs(key)
    fg = bm.foot
    toe = _corners(bm, 'toe')
    toe[:, 0] = fg.pads[1, 0]
    rec = _Clearance(prog)
    for k in (0, 1):
        nosings = _nosings(prog, k)
        for s, x, R in _swing_samples(bm, zd, prog, k):
            tc = x + toe @ R.T
            rec.add(s, float(np.min(tc[:, 2] - _tread_height(prog, tc[:, 0]))), 'toe corner')
            h0 = x + R @ np.array([fg.heel_x, 0.0, fg.sole_z])
            h1 = x + R @ np.array([fg.pads[1, 0], 0.0, fg.sole_z])
            for xe, ze in nosings:
                if h0[0] <= xe <= h1[0]:
                    z = h0[2] + (h1[2] - h0[2]) * (xe - h0[0]) / (h1[0] - h0[0])
                    rec.add(s, z - ze, 'sole over nosing')
    rec.check()


@pytest.mark.parametrize('key', KEYS)
def test_program_joints_stay_within_their_ranges(bm, programs, key):
    """Check every program joint against bm.range_of over a finely sampled period."""
    prog = programs(key)
    q = prog.legs(np.linspace(0.0, prog.T, 4001))
    for j, name in enumerate(PROGRAM_JOINTS):
        lo, hi = bm.range_of(name)
        assert lo <= q[:, j].min() and q[:, j].max() <= hi, (
            f'{name}: [{math.degrees(q[:, j].min()):.2f}, {math.degrees(q[:, j].max()):.2f}] '
            f'deg outside [{math.degrees(lo):.1f}, {math.degrees(hi):.1f}]')


@pytest.mark.parametrize('key', KEYS)
def test_program_is_periodic_smooth_and_the_right_leg_lags_half_a_period(programs, key):
    """Check periodicity in T, right leg = left leg T/2 later, and derivatives vs differences."""
    prog = programs(key)
    t = np.linspace(0.0, prog.T, 257)
    a = prog.legs_all(t)
    b = prog.legs_all(t + prog.T)
    c = prog.legs_all(t + prog.half)
    for x, y, z in zip(a, b, c):
        np.testing.assert_allclose(y, x, atol=1e-9)
        np.testing.assert_allclose(x[:, 3:], z[:, :3], atol=1e-9)
        np.testing.assert_allclose(z[:, 3:], x[:, :3], atol=1e-9)
    # scalar and array evaluation agree
    for i in (0, 100, 200):
        for x, y in zip(prog.legs_all(float(t[i])), a):
            np.testing.assert_allclose(x, y[i], atol=1e-12)
    h = 1e-5 * prog.T
    q_p, dq_p, _ = prog.legs_all(t + h)
    q_m, dq_m, _ = prog.legs_all(t - h)
    for fd, exact in (((q_p - q_m) / (2 * h), a[1]), ((dq_p - dq_m) / (2 * h), a[2])):
        scale = np.max(np.abs(exact))
        np.testing.assert_allclose(fd, exact, atol=1e-5 * scale)
    # the series is the synthesized program: no smoothing that would move the feet
    assert prog.fit_error < 1e-3
    # the legs move: the program is not trivially constant
    assert np.ptp(a[0], axis=0).min() > math.radians(5.0)


# ----------------------------------------------------------------------------- 2. the ZMP law
@pytest.mark.parametrize('key', KEYS)
def test_zmp_law_is_continuous_for_a_smooth_switch(programs, key):
    """Check that prog.zmp(t) (world) has no jump, in particular across half-step boundaries."""
    prog = programs(key)
    assert prog.spec.zmp.blend > 0
    dt = 2e-5 * prog.T
    t = np.arange(0.0, 2 * prog.T, dt)
    p = prog.zmp(t)
    jump = np.linalg.norm(np.diff(p, axis=0), axis=1)
    assert jump.max() < 1e-3, f'ZMP jumps by {jump.max():.4f} m at t = {t[jump.argmax()]:.5f} s'
    for k in range(1, 4):
        a, b = prog.zmp([k * prog.half - 1e-9, k * prog.half + 1e-9])
        np.testing.assert_allclose(a, b, atol=1e-6)
        # at the boundary: the toe point of the foot that was the anchor of half step k-1
        np.testing.assert_allclose(
            b, prog.anchor_position(k - 1)
            + np.array([prog.spec.zmp.toe, (1 if k % 2 else -1) * prog.spec.zmp.lateral, 0.0]),
            atol=1e-6)


def test_stepwise_zmp_law_takes_heel_centre_toe_at_t_ab_t_bc(stepwise):
    """Check the paper's stepwise law (blend = 0): heel, centre, toe switching at t_ab, t_bc."""
    prog = stepwise
    z, half = prog.spec.zmp, prog.half
    eps = 1e-6 * half
    for k in range(4):
        sgn = 1.0 if k % 2 == 0 else -1.0
        base = prog.anchor_position(k)
        t0 = k * half

        def at(u: float) -> np.ndarray:
            return prog.zmp(t0 + u * half)[0] - base

        for u, x in ((prog.spec.double_support + 1e-4, z.heel), (z.t_ab - 1e-6, z.heel),
                     (z.t_ab + 1e-6, z.centre), (0.5 * (z.t_ab + z.t_bc), z.centre),
                     (z.t_bc - 1e-6, z.centre), (z.t_bc + 1e-6, z.toe), (1.0 - 1e-6, z.toe)):
            np.testing.assert_allclose(at(u), [x, sgn * z.lateral, 0.0], atol=1e-12)
        # the jumps are where they belong, and they are the full steps of Fig. 5
        a, b = prog.zmp([t0 + z.t_ab * half - eps, t0 + z.t_ab * half + eps])
        assert b[0] - a[0] == pytest.approx(z.centre - z.heel, abs=1e-12)
        a, b = prog.zmp([t0 + z.t_bc * half - eps, t0 + z.t_bc * half + eps])
        assert b[0] - a[0] == pytest.approx(z.toe - z.centre, abs=1e-12)
        # double support: a straight path from the rear toe point to the front heel point
        rear = prog.anchor_position(k - 1) + np.array([z.toe, -sgn * z.lateral, 0.0])
        front = base + np.array([z.heel, sgn * z.lateral, 0.0])
        for f in (0.0, 0.25, 0.5, 0.75):
            np.testing.assert_allclose(prog.zmp(t0 + f * prog.t_ds)[0],
                                       rear + f * (front - rear), atol=1e-9)


@pytest.mark.parametrize('key', KEYS)
def test_single_support_zmp_is_strictly_inside_the_support_triangle(bm, programs, key):
    """Check that the single-support ZMP lies inside the anchor foot's triangle A-B-C."""
    prog = programs(key)
    tri = bm.params.transducers.points()            # A, B, C relative to N
    for k in (0, 1, 2, 3):
        tau = np.linspace(prog.t_ds, prog.half, 200, endpoint=False)
        p = prog.zmp(k * prog.half + tau) - prog.anchor_position(k)
        np.testing.assert_allclose(p[:, 2], 0.0, atol=1e-12)
        # signed distance to each edge, positive inside (A -> B -> C is clockwise seen from +z)
        dist = []
        for i in range(3):
            a, b = tri[i], tri[(i + 1) % 3]
            e = (b - a) / np.linalg.norm(b - a)
            dist.append((p[:, 0] - a[0]) * e[1] - (p[:, 1] - a[1]) * e[0])
        margin = np.min(dist)
        assert margin > 1e-3, f'the ZMP comes within {margin * 1e3:.2f} mm of an edge (k={k})'


def test_zmp_law_point_equals_the_vectorized_law(bm):
    """Check ZmpLaw.point(t) against ZmpLaw(t) for many t and several law variants."""
    rng = np.random.default_rng(7)
    base = load_gait('upstairs')
    variants = [base, dataclasses.replace(base, zmp=dataclasses.replace(base.zmp, blend=0.0)),
                dataclasses.replace(base, double_support=0.0),
                dataclasses.replace(base, zmp=dataclasses.replace(base.zmp, lateral=-0.02))]
    for spec in variants:
        half = spec.period / 2
        law = ZmpLaw(spec, spec.step_length, spec.rise, bm.params.hip_width, half)
        z = spec.zmp
        special = np.array([0.0, spec.double_support, z.t_ab, z.t_bc, z.t_ab - z.blend / 2,
                            z.t_bc + z.blend / 2, 1.0]) * half
        t = np.concatenate([rng.uniform(0.0, half, 500), special])
        vec = law(t)
        assert vec.shape == (len(t), 3)
        for i, ti in enumerate(t):
            np.testing.assert_allclose(law.point(float(ti)), vec[i], atol=1e-12)
        np.testing.assert_allclose(law(t[3]), vec[3:4], atol=0.0)


# -------------------------------------------------------------------------------- 3. eq. 46
def test_step_length_scales_with_S_and_speed_is_step_per_half_period(bm, zd, programs):
    """Check footprints every S * step_length and the mean pelvis speed step / (T/2).

    The speed is measured on the placed biped: the mean over a period of the pelvis velocity
    when the anchor changes every half step.
    """
    L0 = load_gait('level_flat').step_length
    w = bm.params.hip_width
    for key in ('level_S0.8', 'level_flat', 'level_S1.2', 'level_T2_S0.6'):
        prog = programs(key)
        assert prog.step == pytest.approx(prog.S * L0)
        fp = np.array([prog.anchor_position(k) for k in range(-2, 6)])
        np.testing.assert_allclose(np.diff(fp[:, 0]), prog.S * L0, atol=1e-12)
        np.testing.assert_allclose(np.abs(np.diff(fp[:, 1])), w, atol=1e-12)
        np.testing.assert_allclose(fp[:, 2], 0.0, atol=1e-12)
        assert prog.speed == pytest.approx(prog.S * L0 / (prog.T / 2))
        ts = np.linspace(0.0, prog.T, 120, endpoint=False)
        vx, xs = [], []
        for t in ts:
            k = prog.anchor(float(t))[0]
            _place(zd, prog, float(t), k)
            vx.append(zd.data.qvel[0])
            xs.append(zd.data.qpos[0])
        assert np.mean(vx) == pytest.approx(prog.speed, rel=2e-3)
        _place(zd, prog, ts[7] + prog.T, 2)
        assert zd.data.qpos[0] - xs[7] == pytest.approx(2 * prog.step, abs=1e-9)
    for key in ('upstairs', 'downstairs'):
        prog = programs(key)
        fp = np.array([prog.anchor_position(k) for k in range(-2, 6)])
        np.testing.assert_allclose(np.diff(fp[:, 0]), prog.spec.step_length, atol=1e-12)
        np.testing.assert_allclose(np.diff(fp[:, 2]), prog.spec.rise, atol=1e-12)


def test_doubling_the_period_keeps_the_footprints_and_foot_paths(bm, zd, programs):
    """Check T -> 2T at S = 1: same footprints, half the speed, the feet on the same paths.

    The joint angles differ (the pelvis plan depends on T); the swing foot, placed from the
    joint program, must pass through the same points at the same fraction of the period.
    """
    p1 = programs('level_flat')
    p2 = KinematicProgram(bm, load_gait('level_flat'), 1.0, 2 * p1.T)
    for k in range(-2, 5):
        np.testing.assert_allclose(p2.anchor_position(k), p1.anchor_position(k), atol=0.0)
    assert p2.speed == pytest.approx(p1.speed / 2)
    assert p2.t_ds == pytest.approx(2 * p1.t_ds)
    u = np.linspace(0.0, 1.0, 60, endpoint=False)
    a1, r1 = p1.left_foot(u * p1.T)
    a2, r2 = p2.left_foot(u * p2.T)
    np.testing.assert_allclose(a2, a1, atol=1e-12)
    np.testing.assert_allclose(r2, r1, atol=1e-12)
    for f in np.linspace(0.0, 1.0, 21):
        pos = []
        for prog in (p1, p2):
            _place(zd, prog, f * prog.half, 0)
            x, R = _foot(bm, zd, 'r')
            pos.append((zd.data.site_xpos[bm.sole_site['r']].copy(), R))
        np.testing.assert_allclose(pos[1][0], pos[0][0], atol=POS_TOL)
        np.testing.assert_allclose(pos[1][1], pos[0][1], atol=2e-3)
    q1, q2 = p1.legs(u * p1.T), p2.legs(u * p2.T)
    assert np.max(np.abs(q2 - q1)) < math.radians(20.0)


# ------------------------------------------------------------------ 4. bad gait parameters
def _set(path: tuple, value):
    """Return an edit of a gait map that sets the key at ``path`` to ``value``."""
    def edit(g: dict) -> None:
        d = g
        for p in path[:-1]:
            d = d[p]
        d[path[-1]] = value
    return edit


def _drop(path: tuple):
    """Return an edit of a gait map that deletes the key at ``path``."""
    def edit(g: dict) -> None:
        d = g
        for p in path[:-1]:
            d = d[p]
        del d[path[-1]]
    return edit


BAD_GAITS = [
    ('t_bc_is_half_period', 'level_flat', _set(('zmp', 't_bc'), 1.0),
     ['gaits.level_flat.zmp.t_bc', '< 1']),
    ('t_bc_beyond', 'upstairs', _set(('zmp', 't_bc'), 1.3), ['gaits.upstairs.zmp.t_bc']),
    ('t_ab_after_t_bc', 'level_flat', _set(('zmp', 't_ab'), 0.8),
     ['gaits.level_flat.zmp.t_bc', 't_ab']),
    ('t_ab_equals_t_bc', 'downstairs', _set(('zmp', 't_ab'), 0.75),
     ['gaits.downstairs.zmp.t_bc', 't_ab']),
    ('double_support_too_long', 'level_flat', _set(('double_support',), 0.38),
     ['gaits.level_flat.double_support', 'heel phase']),
    ('missing_step_length', 'level_flat', _drop(('step_length',)),
     ['gaits.level_flat.step_length', 'missing']),
    ('missing_zmp_toe', 'upstairs', _drop(('zmp', 'toe')), ['gaits.upstairs.zmp.toe', 'missing']),
    ('missing_zmp', 'level_flat', _drop(('zmp',)), ['gaits.level_flat.zmp', 'missing']),
    ('string_period', 'level_flat', _set(('period',), 'fast'),
     ['gaits.level_flat.period', 'number']),
    ('string_heel', 'level_flat', _set(('zmp', 'heel'), '-0.06'),
     ['gaits.level_flat.zmp.heel', 'number']),
    ('string_pelvis_bob', 'level_flat', _set(('pelvis_bob',), 'high'),
     ['gaits.level_flat.pelvis_bob', 'number']),
    ('heel_equals_centre', 'level_flat', _set(('zmp', 'heel'), 0.0),
     ['gaits.level_flat.zmp', 'heel']),
    ('heel_ahead_of_centre', 'level_flat', _set(('zmp', 'heel'), 0.05),
     ['gaits.level_flat.zmp', 'heel']),
    ('toe_behind_centre', 'level_flat', _set(('zmp', 'toe'), -0.01),
     ['gaits.level_flat.zmp', 'toe']),
    ('blend_overlap', 'level_flat', _set(('zmp', 'blend'), 0.4), ['gaits.level_flat.zmp.blend']),
    ('negative_step', 'level_flat', _set(('step_length',), -0.5),
     ['gaits.level_flat.step_length']),
    ('float_refine', 'level_flat', _set(('refine',), 2.5), ['gaits.level_flat.refine', 'integer']),
]


@pytest.fixture(scope='module')
def gait_yaml() -> dict:
    """Return the default gait file parsed with yaml.safe_load."""
    return yaml.safe_load(default_config_path('gait.yaml').read_text())


def _write_variant(data: dict, kind: str, edit, path: Path) -> str:
    """Write data with gait ``kind`` edited (its own copy: the merge keys share sub-maps)."""
    data = copy.deepcopy(data)
    g = copy.deepcopy(data['gaits'][kind])
    edit(g)
    data['gaits'][kind] = g
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_unmodified_gait_file_round_trips(gait_yaml, tmp_path):
    """Check that the dumped default file loads to the same specs (the variants' baseline)."""
    path = _write_variant(gait_yaml, 'level_flat', lambda g: None, tmp_path / 'gait.yaml')
    for kind in GAIT_KINDS:
        assert load_gait(kind, path) == load_gait(kind)


@pytest.mark.parametrize('kind, edit, words', [pytest.param(*c[1:], id=c[0]) for c in BAD_GAITS])
def test_bad_gait_parameters_fail_at_load_naming_the_key(gait_yaml, tmp_path, kind, edit, words):
    """Check that a bad gait file raises ConfigError naming the file and the offending key."""
    path = _write_variant(gait_yaml, kind, edit, tmp_path / 'gait.yaml')
    with pytest.raises(ConfigError) as exc:
        load_gait(kind, path)
    msg = str(exc.value)
    assert msg.startswith(path)
    for w in words:
        assert w in msg, f'{w!r} not in {msg!r}'
    # the other gaits of the same file are unaffected
    for other in GAIT_KINDS:
        if other != kind:
            load_gait(other, path)


def test_unknown_gait_kind_and_missing_gait_fail_at_load(gait_yaml, tmp_path):
    """Check an unknown gait kind and a file that lacks one of the gaits."""
    with pytest.raises(ConfigError, match="unknown gait 'sideways'"):
        load_gait('sideways')
    data = copy.deepcopy(gait_yaml)
    del data['gaits']['downstairs']
    path = tmp_path / 'gait.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match='gaits.downstairs: missing key'):
        load_gait('downstairs', str(path))
    load_gait('level_flat', str(path))
    with pytest.raises(ConfigError, match='cannot read'):
        load_gait('level_flat', str(tmp_path / 'absent.yaml'))


# ------------------------------------------------------------------------ 5. lipm_periodic
def test_lipm_periodic_matches_the_analytic_periodic_solution():
    """Check x'' = w^2 (x - p), x(t + T/2) = x(t) + step for a ramp plus sinusoids ZMP."""
    half, step, omega, n = 0.55, 0.42, 3.3, 400
    t = np.arange(n) * half / n
    v = step / half
    nu1 = 2 * np.pi / half
    terms = [(0.03, 1, 0.4), (-0.012, 2, 1.1), (0.005, 5, -0.3)]   # amplitude, harmonic, phase
    p = v * t + 0.01 + sum(a * np.sin(m * nu1 * t + ph) for a, m, ph in terms)
    x, dx, ddx = lipm_periodic(p, half, step, omega)
    g = [omega ** 2 / (omega ** 2 + (m * nu1) ** 2) for _, m, _ in terms]
    xa = v * t + 0.01 + sum(gi * a * np.sin(m * nu1 * t + ph) for gi, (a, m, ph) in zip(g, terms))
    dxa = v + sum(gi * a * m * nu1 * np.cos(m * nu1 * t + ph)
                  for gi, (a, m, ph) in zip(g, terms))
    ddxa = -sum(gi * a * (m * nu1) ** 2 * np.sin(m * nu1 * t + ph)
                for gi, (a, m, ph) in zip(g, terms))
    np.testing.assert_allclose(x, xa, atol=1e-12)
    np.testing.assert_allclose(dx, dxa, atol=1e-10)
    np.testing.assert_allclose(ddx, ddxa, atol=1e-8)
    np.testing.assert_allclose(ddx - omega ** 2 * (x - p), 0.0, atol=1e-8)
    # x(t + T/2) = x(t) + step: the analytic solution it equals has that property, and the
    # returned samples continue across the end of the grid (compare with the next half step)
    tn = t + half
    xan = v * tn + 0.01 + sum(gi * a * np.sin(m * nu1 * tn + ph)
                              for gi, (a, m, ph) in zip(g, terms))
    np.testing.assert_allclose(xan, x + step, atol=1e-12)
    np.testing.assert_allclose(x[-1] + dx[-1] * half / n, x[0] + step, atol=1e-3 * step)
    # a ZMP that stands still has x = p (no motion)
    x0, dx0, ddx0 = lipm_periodic(np.full(n, 0.07), half, 0.0, omega)
    np.testing.assert_allclose(x0, 0.07, atol=1e-12)
    np.testing.assert_allclose(dx0, 0.0, atol=1e-12)


def test_lipm_periodic_solves_the_pendulum_for_the_gait_zmp_law(programs):
    """Check residual and the half-step shift for the real ZMP law (checked by integration)."""
    prog = programs('level_flat')
    n = 2048
    t = np.arange(n) * prog.half / n
    p = prog.zmp_law(t)[:, 0]
    x, dx, ddx = lipm_periodic(p, prog.half, prog.step, prog.omega)
    res = ddx - prog.omega ** 2 * (x - p)
    assert np.max(np.abs(res)) < 1e-6 * prog.omega ** 2
    # integrate x'' = w^2 (x - p) over the half step from (x0, dx0) with RK4 on the law
    w2 = prog.omega ** 2
    h = prog.half / n

    def f(tt: float, y: np.ndarray) -> np.ndarray:
        return np.array([y[1], w2 * (y[0] - prog.zmp_law.point(tt)[0])])
    y = np.array([x[0], dx[0]])
    for i in range(n):
        ti = t[i]
        k1 = f(ti, y)
        k2 = f(ti + h / 2, y + h / 2 * k1)
        k3 = f(ti + h / 2, y + h / 2 * k2)
        k4 = f(ti + h, y + h * k3)
        y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    # the end of the half step is the start shifted by one step, with the same velocity
    assert y[0] == pytest.approx(x[0] + prog.step, abs=1e-4)
    assert y[1] == pytest.approx(dx[0], abs=1e-3)


# ------------------------------------------------------------------------------ 6. leg_ik
def test_leg_ik_round_trip_by_forward_kinematics(bm):
    """Check leg_ik against planar FK and against the MuJoCo model (flat foot, level pelvis)."""
    p = bm.params
    l1, l2 = p.thigh.length, p.shank.length
    rng = np.random.default_rng(3)
    r = rng.uniform(0.55, 0.985, 200) * (l1 + l2)
    a = rng.uniform(-0.6, 0.6, 200)
    dx, dz = r * np.sin(a), r * np.cos(a)
    hip, knee, ankle = leg_ik(dx, dz, l1, l2)
    assert np.all(knee >= 0.0)
    fx = l1 * np.sin(hip) + l2 * np.sin(hip - knee)
    fz = l1 * np.cos(hip) + l2 * np.cos(hip - knee)
    np.testing.assert_allclose(fx, dx, atol=1e-9)
    np.testing.assert_allclose(fz, dz, atol=1e-9)
    np.testing.assert_allclose(hip - knee + ankle, 0.0, atol=1e-12)
    # the model's own kinematics (pelvis at the origin, level)
    m = bm.analysis
    d = mujoco.MjData(m)
    for i in range(0, 200, 20):
        c = np.zeros(8)
        c[0], c[1], c[2] = ankle[i], knee[i], hip[i]
        c[3], c[4], c[5] = ankle[-1 - i], knee[-1 - i], hip[-1 - i]
        d.qpos[:] = 0.0
        d.qpos[3] = 1.0
        bm.set_coords(d.qpos, c)
        mujoco.mj_kinematics(m, d)
        for side, j in (('l', i), ('r', 199 - i)):
            rel = d.xpos[bm.body[f'{side}_foot']] - d.xpos[bm.body[f'{side}_foot'] - 2]
            np.testing.assert_allclose(rel[[0, 2]], [dx[j], -dz[j]], atol=1e-9)
            np.testing.assert_allclose(d.xmat[bm.body[f'{side}_foot']].reshape(3, 3), np.eye(3),
                                       atol=1e-9)
    # a straight leg straight down
    h, k, an = leg_ik(np.array([0.0]), np.array([l1 + l2]), l1, l2)
    np.testing.assert_allclose([h[0], k[0], an[0]], 0.0, atol=1e-6)


# ----------------------------------------------------------- the synthesis behind the program
def test_multibody_refinement_reduces_the_zmp_error(programs):
    """Check that each refinement iteration does not increase the RMS sagittal ZMP error."""
    prog = programs('level_flat')
    h = np.array(prog.refine_history)
    assert 1 <= len(h) <= prog.spec.refine + 1    # it stops early rather than diverge
    assert np.all(np.diff(h) <= 1e-6), f'RMS ZMP error per iteration: {np.round(h, 4)} m'


@pytest.mark.parametrize('key', ['upstairs', 'downstairs'])
def test_stairs_have_no_dynamic_replanning(programs, key):
    """The stair gaits' legs follow their kinematic rule: no multibody refinement."""
    prog = programs(key)
    assert prog.spec.refine == 0 and prog.refine_history == []


def test_unrefined_plan_is_the_inverted_pendulum_solution(bm, zd):
    """Check the plan before refinement: its CoM follows the LIPM solution of the ZMP law.

    Step 3 of the synthesis (module docstring): the pelvis moves so that a linear inverted
    pendulum keeps the ZMP law, corrected for the pelvis-to-CoM offset.  So with psi = theta =
    0 the placed biped's CoM x must equal the periodic solution of x'' = w^2 (x - p).
    """
    prog = KinematicProgram(bm, dataclasses.replace(load_gait('level_flat'), refine=0))
    n = 128
    t = np.arange(n) * prog.half / n
    x, _, _ = lipm_periodic(prog.zmp_law(t)[:, 0], prog.half, prog.step, prog.omega)
    com = np.empty(n)
    for i in range(n):
        _place(zd, prog, float(t[i]), 0)
        com[i] = zd.data.subtree_com[bm.body['pelvis']][0] - prog.anchor_position(0)[0]
    err = com - x
    assert np.max(np.abs(err)) < 3e-3, (
        f'CoM - LIPM: mean {err.mean() * 1e3:.1f} mm, range [{err.min() * 1e3:.1f}, '
        f'{err.max() * 1e3:.1f}] mm')
