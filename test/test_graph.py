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

"""The whole graph of Fig. 18 composed in lock-step: walks, tracks, repeats; K_j matters.

One process per node (processes mode, dead and hung nodes, Ctrl-C): test_graph_processes.py;
the synergy_replanner in the graph: test_graph_replanner.py (both use this file's helpers).
"""

import math

import numpy as np
import pytest

from biped_control.run.graph_config import load_graph_config
from biped_control.run.launch_graph import run_composed
from biped_control.run.recording import read_run, tracking
from biped_control.synthesis.synergy import Synergy

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.fixture(scope='module')
def level09_file(level_synergies):
    """Return the level synergy at S = 0.9 (the gait_change scenarios' library)."""
    return level_synergies[0.9]


def _cfg(level_file, tmp_path, **kw):
    cfg = load_graph_config(None)
    cfg.update(synergy_file=str(level_file), out=str(tmp_path), **kw)
    return cfg


def _run(cfg, bag):
    res = run_composed(cfg, log=lambda *a: None, bag_path=bag)
    return res, read_run(bag)


def test_without_a_bag_path_there_is_no_recorder_to_wait_for(level_file, tmp_path):
    """run_composed with the graph file's ``bag: true`` but no bag_path walks, without a bag.

    Before, the plant waited for the recorder's subscription, which was never made, and the
    launcher stopped after stall_timeout saying that the plant waited for the servos.
    """
    cfg = _cfg(level_file, tmp_path, duration=0.2, bag=True, stall_timeout=5.0)
    res = run_composed(cfg, log=lambda *a: None)
    assert res['ticks'] == 100 and not res['fallen']
    assert not list(tmp_path.rglob('*.mcap')) and not list(tmp_path.rglob('metadata.yaml'))


def test_ten_seconds_upright_and_on_the_program(level_file, tmp_path):
    """10 s of the level gait in lock-step: upright, every drive within 2.5 deg RMS."""
    res, run = _run(_cfg(level_file, tmp_path, duration=10.0), tmp_path / 'bag')
    assert res['ticks'] == 5000 and not res['fallen']
    rms = tracking(run, Synergy.load(level_file))['rms_deg']
    assert np.all(rms < 2.5), rms
    base = run['base']
    assert base[-1, 0] - base[0, 0] > 5.0          # it walked forward (about 1 m/s)
    assert np.min(base[:, 2]) > 0.7                 # the pelvis never dropped
    # the measured ZMP (pad forces) follows the programmed law under the anchor foot
    from biped_control.plant.model import BipedModel
    from biped_control.run.recording import zmp_tracking
    z = zmp_tracking(run, Synergy.load(level_file), BipedModel())
    assert z['median'] < 0.05 and z['p95'] < 0.2, z


@pytest.fixture(scope='module')
def default_run(level_file, tmp_path_factory):
    """Return (result, record) of 1 s of the default graph, bag on: run once, compared thrice.

    The first of the two runs of test_two_runs_give_identical_trajectories, the bank's run of
    test_the_servo_bank_walks_the_per_drive_run and the run with K_j of
    test_without_the_load_feedforward_tracking_is_worse are this same run.
    """
    folder = tmp_path_factory.mktemp('default_run')
    return _run(_cfg(level_file, folder, duration=1.0), folder / 'bag')


def test_two_runs_give_identical_trajectories(level_file, default_run, tmp_path):
    """Lock-step makes the graph deterministic: two 1 s runs record the same ticks.

    The first run passes the per-tick topics in the process (the default, nodes.intra_process),
    the second over DDS (``intra_process: false``): the same joint states, torques and pad
    forces, bit for bit.
    """
    res, a = default_run
    assert res['intra_process_deliveries'] > 6 * 500       # six per tick and more
    res_b, b = _run(_cfg(level_file, tmp_path, duration=1.0, intra_process=False),
                    tmp_path / 'b')
    assert res_b['intra_process_deliveries'] is None
    assert len(a["t"]) == len(b["t"]) == 501       # ticks 0..500
    for key in ('q', 'tau', 'forces'):
        np.testing.assert_array_equal(a[key], b[key])


def test_the_servo_bank_walks_the_per_drive_run(level_file, default_run, tmp_path):
    """One joint_servo for the 8 drives (the default) is the graph of 8 servos, bit for bit.

    Lock-step with the default compensation (the transducer path: dM through the bank).
    """
    cfg = _cfg(level_file, tmp_path, duration=1.0)
    assert cfg['servo_bank'] and cfg['compensation'] != 'none'
    _, a = default_run                                  # _run(cfg, ...): the default graph
    _, b = _run(_cfg(level_file, tmp_path, duration=1.0, servo_bank=False), tmp_path / 'eight')
    assert len(a['t']) == len(b['t']) == 501
    np.testing.assert_array_equal(a['q'], b['q'])
    np.testing.assert_array_equal(a['tau'], b['tau'])


def test_without_the_load_feedforward_tracking_is_worse(level_file, default_run, tmp_path):
    """Same gains, K_j off: the RMS joint error over 1 s is several times larger."""
    syn = Synergy.load(level_file)
    _, on = default_run                                 # the default graph: K_j on
    _, off = _run(_cfg(level_file, tmp_path, duration=1.0, feedforward=False), tmp_path / 'off')
    r_on = np.sqrt(np.mean(tracking(on, syn)['rms_deg'] ** 2))
    r_off = np.sqrt(np.mean(tracking(off, syn)['rms_deg'] ** 2))
    assert r_off > 3 * r_on, (r_on, r_off)


def _step_boundary_after(t, synergy_file):
    """Return the first step boundary (a multiple of T/2) after time t."""
    half = 0.5 * Synergy.load(synergy_file).period
    return math.ceil(t / half + 1e-9) * half


def test_S_changed_while_walking(level_file, level09_file, tmp_path):
    """A gait command at t = 1.0 s: every generator switches at the next step boundary."""
    from biped_control.run.summary import reference_program
    lib = level09_file
    T = Synergy.load(lib).period
    cfg = _cfg(level_file, tmp_path, duration=3.0, synergy_library=[str(lib)],
               gait_change={'t': 1.0, 'S': 0.9, 'T': T})
    res, run = _run(cfg, tmp_path / 'bag')
    assert not res['fallen']
    # 8 generators, the feedforward, the transducer block and the compensator (the default
    # graph runs the whole Fig. 18)
    assert len(res['switch_times']) == 11
    times = set(res['switch_times'].values())
    assert len(times) == 1 and times.pop() == pytest.approx(_step_boundary_after(1.0, level_file))
    ref = reference_program(cfg)
    late = run['t'] > 2.0                                # after the blend: the S = 0.9 program
    err = np.degrees(run['q'][late] - ref.evaluate(run['t'][late])[0])
    assert np.sqrt(np.mean(err ** 2)) < 2.5


@pytest.mark.parametrize('mode', ['gyro', 'auto'])
def test_a_push_with_the_compensator_in_the_loop(level_file, tmp_path, mode):
    """A 20 N push on the trunk with the compensating-moment block on: upright, dM applied.

    (The largest pushes survived, by mode, direction and phase: docs/bench/closed_loop.md.)
    """
    cfg = _cfg(level_file, tmp_path, duration=3.0, compensation=mode,
               push={'t': 1.5, 'body': 'trunk', 'force': [20.0, 0.0, 0.0]})
    res, run = _run(cfg, tmp_path / 'bag')
    assert not res['fallen'] and res['pushes'][0]['t'] == 1.5
    assert res['rejected_messages'] == 0
    dM = run['compensation']
    assert len(dM) > 1000 and np.max(np.abs(dM)) > 1.0      # the block did act


def test_sensor_delay_in_the_graph(level_file, tmp_path):
    """graph.sensor_delay: the servos and blocks see the plant that much late, exactly.

    With 4 ms (two ticks) the joint_states of ticks 0-2 hold the initial state (the history
    before t = 0 is that state) and tick 3 holds the state at 2 ms, which is the undelayed
    run's tick 1 (both runs gave the same commands in tick 0).
    """
    _, a = _run(_cfg(level_file, tmp_path, duration=0.02), tmp_path / 'a')
    _, b = _run(_cfg(level_file, tmp_path, duration=0.02, sensor_delay=0.004), tmp_path / 'b')

    def at(run, t):
        k = int(np.flatnonzero(np.isclose(run['t'], t))[0])
        return run['q'][k]

    for t in (0.0, 0.002, 0.004):
        np.testing.assert_array_equal(at(b, t), at(a, 0.0))
    np.testing.assert_array_equal(at(b, 0.006), at(a, 0.002))
    assert not np.array_equal(at(a, 0.002), at(a, 0.0))
    with pytest.raises(ValueError, match='sensor_delay'):
        from biped_control.run.graph_config import check_graph
        check_graph(_cfg(level_file, tmp_path, sensor_delay=0.0015))


def test_the_pipelined_graph_is_the_delayed_graph(level_file, tmp_path):
    """graph.pipeline: the same run as without, over DDS, and as the reference loop's.

    With sensor_delay one control period, the plant publishes tick k+1 before tick k's
    commands are in, so the transducer block, the compensator and the servos have two ticks
    in flight, their inputs arriving interleaved over DDS (``intra_process: false``): they
    answer in the order of the ticks (nodes.common.TickJoin).  The joint states and pad
    forces are those of the graph without pipeline bit for bit, the torques one tick older;
    the reference loop with the same delay gives the same states (it records the state of
    the tick, the graph the reading one tick old).
    """
    from biped_control.nodes.programs import PROGRAM_PARAMS
    from biped_control.run import control_loop
    runs = {}
    for pipe in (False, True):
        cfg = _cfg(level_file, tmp_path, duration=0.5, sensor_delay=0.002, pipeline=pipe,
                   intra_process=False)
        res, runs[pipe] = _run(cfg, tmp_path / f'bag_{pipe}')
        assert res['status'] == 0 and res['pipeline'] is pipe and not res['fallen']
    a, b = runs[False], runs[True]
    n = len(a['t'])
    assert n == 251 and len(b['t']) >= n
    for key in ('q', 'forces'):
        np.testing.assert_array_equal(a[key], b[key][:n])
    np.testing.assert_array_equal(a['tau'][:-1], b['tau'][1:n])
    p = {s.name: s.default for s in PROGRAM_PARAMS}
    ref = control_loop.run(Synergy.load(level_file), 0.5, control_dt=cfg['control_period'],
                           compensation=cfg['compensation'], bandwidth_hz=cfg['bandwidth_hz'],
                           program_knots=p['window'] / (p['points'] - 1), sensor_delay=0.002,
                           frontal_bandwidth_hz=cfg['frontal_bandwidth_hz'])
    np.testing.assert_array_equal(b['q'][1:n], ref['q'][:n - 1])
    assert cfg['compensation'] != 'none' and np.abs(ref['dM']).max() > 0.1   # feedback on


def test_the_graph_reproduces_the_reference_loop_tick_for_tick(level_file, tmp_path):
    """Composed lock-step graph against run.control_loop.run, the same Fig. 18 in one process.

    With ``program_knots`` the loop plays the program and K_j as the graph's servos do (cubic
    Hermite between the published knots); the joint states are then bit-identical at every
    tick over 2 s (1000 ticks), without the feedback blocks and with the shipped transducer
    path (the transducer node and the loop compute eqs. 35-39 with the same
    blocks.transducer.TransducerBlock, the compensator node and the loop eq. 30 with the same
    Compensator).
    """
    from biped_control.nodes.programs import PROGRAM_PARAMS
    from biped_control.run import control_loop
    syn = Synergy.load(level_file)
    p = {s.name: s.default for s in PROGRAM_PARAMS}
    h = p['window'] / (p['points'] - 1)         # the generators' knot spacing (5 ms)
    out = {}
    for comp in ('none', 'transducer'):
        cfg = _cfg(level_file, tmp_path, duration=2.0, compensation=comp)
        res, run = _run(cfg, tmp_path / f'bag_{comp}')
        ref = control_loop.run(syn, 2.0, control_dt=cfg['control_period'], compensation=comp,
                               bandwidth_hz=cfg['bandwidth_hz'], program_knots=h,
                               frontal_bandwidth_hz=cfg['frontal_bandwidth_hz'])
        assert not res['fallen'] and not ref['fallen']
        n = len(ref['t'])
        assert len(run['t']) >= n
        np.testing.assert_allclose(run['t'][:n], ref['t'], rtol=0, atol=1e-12)
        out[comp] = (np.asarray(run['q'][:n]), ref)
    q, ref = out['none']
    np.testing.assert_array_equal(q, ref['q'])                  # bit for bit, 1000 ticks
    assert np.abs(out['transducer'][0] - q).max() > 1e-4        # the feedback acted
    q, ref = out['transducer']
    np.testing.assert_array_equal(q, ref['q'])
