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

"""The single-process loop of Fig. 18 (biped_control.run.control_loop) on the level gait."""

import math

import numpy as np
import pytest

from biped_control.blocks import compensation
from biped_control.blocks import program
from biped_control.run import control_loop as cl
from biped_control.plant.model import BipedModel, COORDS
from biped_control.plant.simulation import Plant
from biped_control.blocks.servo import equivalent_input
from biped_control.synthesis.synergy import Synergy


@pytest.fixture(scope='module')
def bm():
    """Return the default biped."""
    return BipedModel()


@pytest.fixture(scope='module')
def syn(level_synergies):
    """Return the shipped level gait (conftest: synthesized once per session)."""
    return Synergy.load(level_synergies[1.0])


def test_reset_matches_the_synergy_in_single_support(bm, syn):
    """At t = 0.3 T the pads carry the required vertical force at the prescribed ZMP."""
    pl = Plant(bm)
    info = pl.reset_from_synergy(syn, 0.3)
    f = pl.transducer_forces()
    assert info['anchor'] == 'l' and np.all(f[3:] == 0.0) and np.all(f[:3] > 10.0)
    assert abs(f.sum() - info['ground_force'][2]) < 0.01 * info['ground_force'][2]
    i = int(0.3 / syn.period * len(syn.t))
    assert np.linalg.norm(pl.zmp()[:2] - syn.zmp[i, :2]) < 5e-3


def test_function_generators_and_feedforward_are_periodic(syn):
    """phi_j(t) and F_Lj(t) repeat with T; K_j is servo.equivalent_input of the loads."""
    fg, ff = program.FunctionGenerators(syn), program.LoadFeedforward(syn)
    T = syn.period
    for t in (0.013, 0.4, 0.77):
        np.testing.assert_allclose(fg(t + 3 * T), fg(t), atol=1e-9)
        F, dF = ff.loads(t)
        F3, dF3 = ff.loads(t + 3 * T)
        np.testing.assert_allclose(F3, F, atol=1e-8)
        sp = cl.make_servo_params(syn)
        K = ff.equivalent_input(t, fg(t, 1), sp)
        j = COORDS.index('r_knee')
        Kj, _ = equivalent_input(F[j], dF[j], 0.0, fg(t, 1)[j], sp[j])
        assert abs(K[j] - float(Kj)) < 1e-12


def test_servo_params_defaults(syn):
    """Geometric-mean inertia for every drive, the frontal drive at its own bandwidth."""
    sp = cl.make_servo_params(syn, 5.0, 1.0)
    J = program.reflected_inertia(syn, 'geometric')
    w5, w1 = 2 * np.pi * 5.0, 2 * np.pi * 1.0
    k = COORDS.index('frontal')
    assert abs(sp[0].kp - J[0] * w5 ** 2) < 1e-9 * sp[0].kp
    assert abs(sp[k].kp - J[k] * w1 ** 2) < 1e-9 * sp[k].kp
    peak = np.max(np.abs(syn.loads), axis=0)
    assert all(p.tau_max >= 1.25 * pk - 1e-9 for p, pk in zip(sp, peak))
    d = np.diagonal(syn.A[:, :, :8], axis1=1, axis2=2)
    assert program.reflected_inertia(syn, 'min')[0] == d[:, 0].min()


def test_feedforward_tracks_better_at_the_same_gain(bm, syn):
    """One second of walking: with K_j the RMS joint error is far smaller than without."""
    sp = cl.make_servo_params(syn)
    on = cl.summarize(cl.run(syn, 1.0, servo_params=sp, feedforward=True, bm=bm))
    off = cl.summarize(cl.run(syn, 1.0, servo_params=sp, feedforward=False, bm=bm))
    assert not on['fallen']
    assert on['rms_all_deg'] < 0.3 * off['rms_all_deg'], (on['rms_deg'], off['rms_deg'])
    assert on['rms_all_deg'] < 1.5


def test_default_loop_stays_upright(bm, syn):
    """The default loop (K_j on, no compensation) walks 2.5 s upright and forward."""
    res = cl.run(syn, 2.5, bm=bm)
    s = cl.summarize(res)
    assert not res['fallen'] and s['walked_s'] == 2.5
    assert s['distance_m'] > 1.8                     # about 1 m/s
    assert s['zmp_err_rms_m'] < 0.15
    assert res['t'].shape == (1250,) and res['q'].shape == (1250, 8)


def test_loop_is_deterministic(bm, syn):
    """Two runs with the same inputs give bit-identical records (with compensation)."""
    kw = dict(duration=0.4, compensation='gyro', push=cl.Push(0.1, 'trunk', (30.0, 0, 0), 0.05),
              bm=bm)
    a, b = cl.run(syn, **kw), cl.run(syn, **kw)
    for key in ('q', 'dq', 'torques', 'dM', 'forces', 'base_pos'):
        assert np.array_equal(a[key], b[key]), key


def test_gyro_compensation_vanishes_on_the_program_while_the_foot_rolls(level_file):
    """On the program, eq. 25 as printed (deviations 'both') gives no moments, in every phase.

    The plant placed on the program (no settling) at synergy samples of the heel roll, the
    flat foot and the toe roll: the IMU reads the anchor's programmed roll, which the block
    takes as the ideal tipping; with that roll left out (xi° = 0) the heel-roll sample asks for
    tens of N m.
    """
    from biped_control.plant.model import BipedModel
    from biped_control.plant.simulation import Plant
    from biped_control.synergy_file import Synergy
    syn = Synergy.load(level_file)
    fg = program.FunctionGenerators(syn)
    g = compensation.GyroCompensation(syn)
    assert g.p.deviations == 'both'
    plant = Plant(BipedModel())
    codes = syn.contact[:, 0]
    picks = {c: int(np.flatnonzero(codes == c)[len(np.flatnonzero(codes == c)) // 4])
             for c in (-1, 3, 1)}                         # heel, flat (sole), toe
    for code, k in picks.items():
        t = float(syn.t[k])
        plant.reset_from_synergy(syn, t, settle=False)
        q, dq = plant.joint_state()
        gyro, _, quat = plant.imu()
        anchor = fg.anchor(t)
        dM = g.moments(t, anchor, q, dq, gyro, quat, fg, t)
        assert np.abs(dM).max() < 1e-6, (code, dM)
        if code == -1:
            xi, _ = g.tipping(anchor, q, dq, gyro, quat)
            assert abs(xi[0]) > np.radians(1.0)            # the programmed heel roll
            nominal = g._nominal
            g._nominal = (np.zeros_like(nominal[0]), np.zeros_like(nominal[1]))
            assert np.abs(g.moments(t, anchor, q, dq, gyro, quat, fg, t)).max() > 10.0
            g._nominal = nominal


def test_gyro_compensation_vanishes_on_the_synergy_and_restores(syn):
    """The moments vanish on the ideal synergy (eqs. 21-24) and oppose internal errors."""
    fg = program.FunctionGenerators(syn)
    g = compensation.GyroCompensation(
        syn, compensation.CompensationParams(deviations='internal'))
    t = 0.3
    q, dq = fg(t), fg(t, 1)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    # the trunk orientation the synergy implies: pitch = B[4] phi (xi = 0), no roll
    pitch = syn.B[0][4, :8] @ q
    quat = np.array([np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0])
    gyro = np.array([0.0, syn.B[0][4, :8] @ dq, 0.0])
    xi, dxi = g.tipping('l', q, dq, gyro, quat)
    np.testing.assert_allclose(xi, 0.0, atol=1e-12)
    np.testing.assert_allclose(dxi, 0.0, atol=1e-12)
    dM = g.moments(t, 'l', q, dq, gyro, quat, fg, t)
    assert np.abs(dM).max() < 1e-9
    rng = np.random.default_rng(3)
    internal = compensation.GyroCompensation(
        syn, compensation.CompensationParams(deviations='internal'))
    for _ in range(5):
        e = rng.normal(0.0, 0.01, 8)
        dM = internal.moments(t, 'l', q + e, dq, gyro, level, fg, t)
        assert e @ dM < 0.0                  # A is positive definite: dM opposes the error


def test_transducer_increments_and_validity(bm, syn):
    """Eq. 35 about the nominal ZMP: CoP ahead of it gives M_y < 0; off when a pad unloads."""
    tc = compensation.TransducerCompensation(syn, bm)
    i = int(0.3 / syn.period * len(syn.t))                # single support on the left foot
    assert syn.anchor[i] == 0
    td = bm.params.transducers
    pads = np.array([[-td.d1, 0.0], [td.d2, td.s], [td.d2, -td.s]])    # about N (Fig. 9)
    p = syn.zmp[i, :2] - syn.anchor_pos[i, :2]
    F = np.array([300.0, 200.0, 200.0, 0.0, 0.0, 0.0])
    values, unloaded = tc.block.feedback(i, 'l', F)
    cop = F[:3] @ pads / F[:3].sum()
    assert not unloaded and values[6] == 1.0
    assert abs(values[3] + (cop[0] - p[0]) * F.sum()) < 1e-9           # dM_y
    assert abs(values[2] - (cop[1] - p[1]) * F.sum()) < 1e-9           # dM_x
    dM = tc.moments(0.3, i, 'l', F)
    assert np.all(np.isfinite(dM)) and np.abs(dM).max() > 0.0
    F[1] = 0.0
    assert tc.block.feedback(i, 'l', F)[1] == ('B',)
    assert not tc.moments(0.3, i, 'l', F).any()


def test_run_rejects_bad_arguments(bm, syn):
    """Unknown modes and control periods that are not whole plant steps raise ValueError."""
    with pytest.raises(ValueError):
        cl.run(syn, 0.01, compensation='magic', bm=bm)
    with pytest.raises(ValueError):
        cl.run(syn, 0.01, control_dt=0.0015, bm=bm)
    with pytest.raises(ValueError):
        cl.run(syn, 0.01, sensor_delay=-1, bm=bm)
    with pytest.raises(ValueError):
        cl.run(syn, 0.01, sensor_delay=0.0015, bm=bm)     # not whole plant steps


def test_sensor_delay_feeds_older_readings(bm, syn):
    """With sensor_delay d the servos see the plant d earlier: the same tick 0, then apart.

    Tick 0 sees the initial state either way (the history before t = 0 is that state); the
    torques of a delayed run at tick k are those of the servos fed with the state at
    t_k - d, so the runs part once the plant has moved.
    """
    a = cl.run(syn, 0.05, bm=bm)
    b = cl.run(syn, 0.05, bm=bm, sensor_delay=0.004)
    assert np.array_equal(a['torques'][0], b['torques'][0])
    assert not np.array_equal(a['torques'][5:], b['torques'][5:])
    assert np.array_equal(b['torques'], cl.run(syn, 0.05, bm=bm, sensor_delay=0.004)['torques'])


def test_late_commands_held_to_first_order_keep_the_walk(syn):
    """late_share: ticks drawn late step on the previous demands; the first-order hold carries.

    At 250 Hz with the shipped transducer path, 30 % of the ticks late (seeded: the same
    ticks for both holds), 10 s: held at their value the demands miss the program's and the
    feedforward's motion over the tick, and the tracking error more than doubles, with ticks
    without ground force (docs/bench/late_commands.md: the 60 s run falls); held to first
    order with the servos' rates, the tracking is within a fifth of the run without late
    ticks, and no tick loses the ground.
    """
    kw = dict(control_dt=0.004, compensation='transducer', late_share=0.3, seed=1)
    first = cl.run(syn, 10.0, command_hold='first_order', **kw)
    zero = cl.run(syn, 10.0, command_hold='zero_order', **kw)
    base = cl.summarize(cl.run(syn, 10.0, control_dt=0.004, compensation='transducer'))
    assert 0.25 < first['late'].mean() < 0.35 and not first['late'][0]
    assert np.array_equal(first['late'][:len(zero['t'])], zero['late'])   # the same draws
    s, z = cl.summarize(first), cl.summarize(zero)
    assert not first['fallen'] and s['no_force_ticks'] == 0, s
    assert s['rms_all_deg'] < 1.2 * base['rms_all_deg'], (s, base)
    assert z['rms_all_deg'] > 2.0 * s['rms_all_deg'] and z['no_force_ticks'] > 0, z
    with pytest.raises(ValueError, match='late_share'):
        cl.run(syn, 0.01, late_share=0.1, rate_loop='servo')


def test_a_stiffer_stance_ankle_acts_on_the_loaded_ankle(syn):
    """stance_gain 3 raises the feedback gain of an ankle in proportion to its foot's load.

    At the first tick whose torques differ from the run at the default gain (just after the
    left heel strike: the right foot, on its toe line, carries almost all the weight) the right
    ankle's differs a hundred times more than any other (those only through the motion within
    the tick, whose rate the drives feed back at every physics step); stance_gain 1 is the
    default run bit for bit.  (With the elliptic friction cone the stance ankle already sits
    within 0.2 deg of its program, and 2 or 3 times the gain makes the lock-step walk fall at
    about 7 s: docs/bench/stance_gain.md.)
    """
    soft = cl.run(syn, 0.2, compensation='transducer')
    stiff = cl.run(syn, 0.2, compensation='transducer', stance_gain=3.0)
    forces = soft['forces'][0]
    assert forces[3:].sum() > 0.9 * forces.sum()                 # the right foot carries it
    diff = np.abs(stiff['torques'] - soft['torques'])
    k = int(np.argmax(np.any(diff > 0.0, axis=1)))          # the first tick that differs
    d = diff[k]
    assert 0 < k < 10 and d[3] > 100.0 * np.delete(d, 3).max(), (k, d)   # the right ankle's
    assert np.array_equal(soft['torques'],
                          cl.run(syn, 0.2, compensation='transducer', stance_gain=1.0)['torques'])
    with pytest.raises(ValueError, match='stance_gain'):
        cl.run(syn, 0.01, stance_gain=0.0)


def test_the_error_against_the_program_at_the_readings_time(syn):
    """With program_at_reading and 5 ms of delay the servos track closer; without, no change.

    The tracking error is the summary's (against the program at the tick); taking the
    servos' error against the program at the reading's time cuts it by more than a quarter over 3 s
    (0.51 against 0.22 deg RMS over 60 s: docs/bench/stance_gain.md).
    """
    late = cl.summarize(cl.run(syn, 3.0, sensor_delay=0.005), settle=1.0)
    at_reading = cl.summarize(cl.run(syn, 3.0, sensor_delay=0.005, program_at_reading=True),
                              settle=1.0)
    assert not late['fallen'] and not at_reading['fallen']
    assert at_reading['rms_all_deg'] < 0.75 * late['rms_all_deg'], (late, at_reading)
    a = cl.run(syn, 0.2)
    assert np.array_equal(a['torques'], cl.run(syn, 0.2, program_at_reading=True)['torques'])


def test_the_level_gait_walks_a_minute_with_the_whole_fig18(syn):
    """Lock-step, feedforward, the transducer path, 5 ms of sensor delay: 60 s upright.

    (The shipped configuration, config/graph.yaml, with the delay of the issue's must-hold.)
    Measured contact: no tick without ground force; the centre of pressure against the ZMP
    law in single support within the must-hold's figures, 1 cm (median) and 3 cm (p95)
    (measured: 0.79 and 1.99 cm; 0.30 and 1.00 cm without the delay, docs/bench/
    closed_loop.md); the transducer path acts; the heading stays within 5 deg.  The
    transducer method is valid in more than half of single support (59 % measured).
    """
    s = cl.summarize(cl.run(syn, 60.0, compensation='transducer', sensor_delay=0.005))
    assert not s['fallen'] and s['walked_s'] == 60.0
    assert s['no_force_ticks'] == 0, s
    assert s['cop_err_median_m'] < 0.01 and s['cop_err_p95_m'] < 0.03, s
    assert s['transducer_valid_frac'] > 0.5, s
    assert s['path_share']['transducer'] > 0.05
    assert abs(s['heading_deg']) < 5.0 and s['distance_m'] > 40.0


def test_the_gyro_path_carries_a_delay_and_a_push_feedforward_alone_does_not(syn):
    """Eq. 25 as printed (the foot's tipping against the program's): 5 ms of delay, a push.

    ``auto`` (the transducer path while the anchor's pads are loaded, the gyro path when one
    unloads) walks 10 s with 5 ms of sensor delay (with the joint-space gyro path it fell
    within a second); a 30 N forward trunk push (0.1 s) a quarter into the step fells the
    biped with feedforward alone and not with the gyro path (docs/bench/closed_loop.md: the
    largest survived there are 12.5 and 31.25 N).
    """
    s = cl.summarize(cl.run(syn, 10.0, compensation='auto', sensor_delay=0.005))
    assert not s['fallen'] and s['walked_s'] == 10.0, s
    assert s['path_share']['gyro'] > 0.05 and s['path_share']['transducer'] > 0.05
    kick = cl.Push(2.0 + syn.period / 8, 'trunk', (30.0, 0.0, 0.0), 0.1)
    assert cl.run(syn, 5.0, push=kick)['fallen']
    assert not cl.run(syn, 5.0, compensation='gyro', push=kick)['fallen']


@pytest.mark.parametrize('hz', [100, 200])
def test_slower_control_rates_walk(syn, hz):
    """At 100 and 200 Hz control (the drives' rate loops still at every physics step): 10 s."""
    s = cl.summarize(cl.run(syn, 10.0, control_dt=1.0 / hz))
    assert not s['fallen'] and s['no_force_ticks'] == 0
    assert s['rms_all_deg'] < 1.0, s


def test_the_rate_loop_at_the_drive_is_what_carries_a_delay(syn):
    """The whole PD law on a reading 2 ms old falls within a second; at the drive it walks.

    (The frozen-time analysis of why: bench/bench_delay_modes.py.)
    """
    old = cl.run(syn, 2.0, sensor_delay=0.002, rate_loop='servo')
    new = cl.run(syn, 2.0, sensor_delay=0.002)
    assert old['fallen'] and old['t_fall'] < 1.0
    assert not new['fallen']
    with pytest.raises(ValueError, match='rate_loop'):
        cl.run(syn, 0.01, rate_loop='valve')


def test_the_load_estimate_carries_a_lighter_plant(syn):
    """Plant masses 10 % below the model's: the load estimate keeps the feet on the ground.

    With K_j of the model's loads the biped walks 10 s, but with ticks without ground force
    and the tracking several times worse; with the load estimate (the transducers' total over
    the vertical force the synergy plans at the same phase, 0.3 s) no tick loses the ground,
    the tracking is that of the nominal plant's walk within a half, and the estimate settles at
    the plant's scale.
    """
    off = cl.summarize(cl.run(syn, 10.0, plant_mass_scale=0.9), settle=2.0)
    res = cl.run(syn, 10.0, plant_mass_scale=0.9, load_estimate=0.3)
    on = cl.summarize(res, settle=2.0)
    nominal = cl.summarize(cl.run(syn, 10.0), settle=2.0)
    assert off['no_force_ticks'] > 0 and off['rms_all_deg'] > 4.0 * on['rms_all_deg'], off
    assert not res['fallen'] and on['no_force_ticks'] == 0, on
    assert on['rms_all_deg'] < 1.5 * nominal['rms_all_deg'], (on, nominal)
    assert abs(np.median(res['load_scale'][-1000:]) - 0.9) < 0.02


def test_the_planned_vertical_force_is_the_plants_own_on_the_program(syn, bm):
    """The estimator's reference against the simulated plant held on the program.

    At the reset onto the synergy (phase 0.3 T, single support) the plant's pads carry the
    planned vertical ground force (Plant.reset_from_synergy settles onto it), so the first
    reading gives a ratio of 1; on a plant 10 % lighter the planned force is 10 % above.
    """
    from biped_control.blocks.load_estimate import LoadEstimator, planned_vertical_force
    from biped_control.plant.simulation import Plant
    planned = planned_vertical_force(syn, bm)
    weight = bm.total_mass * 9.81
    assert 0.5 * weight < np.min(planned) and np.max(planned) < 3.0 * weight
    assert abs(np.mean(planned) / weight - 1.0) < 0.02     # the vertical momentum is periodic
    t = 0.3 * syn.period
    plant = Plant(bm)
    info = plant.reset_from_synergy(syn, t)
    est = LoadEstimator(syn, bm, 0.1, planned=planned)
    assert est.planned_at(t) == pytest.approx(info['ground_force'][2], rel=2e-3)  # the sample
    total = float(np.sum(plant.transducer_forces()))
    assert total == pytest.approx(est.planned_at(t), rel=0.02)
    with pytest.raises(ValueError):
        LoadEstimator(syn, bm, 0.0, planned=planned)


def test_engage_margin_gates_the_compensating_block(syn):
    """engage_margin: the block acts only while the margin of eqs. 72-74 is below it.

    Above every margin the run is the always-engaged one, below every margin the uncompensated
    one, tick for tick; in between the block acts on some ticks and not on others, and the
    record holds the margin the stability_monitor node would publish.
    """
    T = 0.6
    always = cl.run(syn, T, compensation='transducer')
    never = cl.run(syn, T, compensation='none')
    hi = cl.run(syn, T, compensation='transducer', engage_margin=math.inf)
    lo = cl.run(syn, T, compensation='transducer', engage_margin=-math.inf)
    np.testing.assert_array_equal(hi['q'], always['q'])
    np.testing.assert_array_equal(lo['q'], never['q'])
    assert np.all(np.isnan(always['margin'])) and np.all(np.isfinite(hi['margin']))
    assert np.all(hi['margin'] <= 1.0 + 1e-12)
    mid = cl.run(syn, T, compensation='transducer', engage_margin=0.9)
    acted = np.any(mid['dM'] != 0.0, axis=1)
    low = mid['margin'] < 0.9
    assert acted.any() and not acted[~low].any()
