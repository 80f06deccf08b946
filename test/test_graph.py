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

"""The whole graph of Fig. 18 in lock-step: walks, tracks, repeats; K_j matters; dead nodes."""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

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


def _child_env():
    """Return the environment of a launcher child: a DDS domain of its own."""
    return dict(os.environ, ROS_DOMAIN_ID=str((int(os.environ['ROS_DOMAIN_ID']) + 50) % 101 + 1))


def _descendants(pid: int) -> list:
    """Return the PIDs of every descendant of ``pid`` (from the parent PIDs in /proc)."""
    parent = {}
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except (OSError, IndexError):
            continue
        parent[int(stat.parent.name)] = int(fields[1])
    out, todo = [], [pid]
    while todo:
        p = todo.pop(0)
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        todo += kids
    return out


def _cmdline(pid: int) -> str:
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


def _own_child(pid: int, text: str, timeout: float = 60.0):
    """Return the PID of our launcher ``pid``'s descendant whose command line has ``text``.

    By PID, never by name: another graph on this machine has processes of the same name.
    """
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        for c in _descendants(pid):
            if text in _cmdline(c):
                return c
        time.sleep(0.5)
    return None


def _alive(pids) -> list:
    """Return those of ``pids`` still running (not zombies)."""
    left = []
    for p in pids:
        try:
            state = Path(f'/proc/{p}/stat').read_text().rsplit(')', 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if state != 'Z':
            left.append(p)
    return left


def _cfg(level_file, tmp_path, **kw):
    cfg = load_graph_config(None)
    cfg.update(synergy_file=str(level_file), out=str(tmp_path), **kw)
    return cfg


def _run(cfg, bag):
    res = run_composed(cfg, log=lambda *a: None, bag_path=bag)
    return res, read_run(bag)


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


def test_two_runs_give_identical_trajectories(level_file, tmp_path):
    """Lock-step makes the graph deterministic: two 1 s runs record the same joint states."""
    _, a = _run(_cfg(level_file, tmp_path, duration=1.0), tmp_path / 'a')
    _, b = _run(_cfg(level_file, tmp_path, duration=1.0), tmp_path / 'b')
    assert len(a["t"]) == len(b["t"]) == 501       # ticks 0..500
    np.testing.assert_array_equal(a['q'], b['q'])
    np.testing.assert_array_equal(a['tau'], b['tau'])


def test_the_servo_bank_walks_the_per_drive_run(level_file, tmp_path):
    """One joint_servo for the 8 drives (the default) is the graph of 8 servos, bit for bit.

    Lock-step with the default compensation (the transducer path: dM through the bank).
    """
    cfg = _cfg(level_file, tmp_path, duration=1.0)
    assert cfg['servo_bank'] and cfg['compensation'] != 'none'
    _, a = _run(cfg, tmp_path / 'bank')
    _, b = _run(_cfg(level_file, tmp_path, duration=1.0, servo_bank=False), tmp_path / 'eight')
    assert len(a['t']) == len(b['t']) == 501
    np.testing.assert_array_equal(a['q'], b['q'])
    np.testing.assert_array_equal(a['tau'], b['tau'])


def test_without_the_load_feedforward_tracking_is_worse(level_file, tmp_path):
    """Same gains, K_j off: the RMS joint error over 1 s is several times larger."""
    syn = Synergy.load(level_file)
    _, on = _run(_cfg(level_file, tmp_path, duration=1.0), tmp_path / 'on')
    _, off = _run(_cfg(level_file, tmp_path, duration=1.0, feedforward=False), tmp_path / 'off')
    r_on = np.sqrt(np.mean(tracking(on, syn)['rms_deg'] ** 2))
    r_off = np.sqrt(np.mean(tracking(off, syn)['rms_deg'] ** 2))
    assert r_off > 3 * r_on, (r_on, r_off)


def test_a_killed_node_stops_the_graph_and_is_named(level_file, tmp_path):
    """Processes mode: killing the servo bank ends every process; the launcher names it."""
    import yaml
    cfg = {'graph': {**_cfg(level_file, tmp_path, duration=0.0), 'mode': 'processes'}}
    cfg['graph'].pop('synergy_file')
    cfg['graph']['synergy_file'] = str(level_file)
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump(cfg))
    env = _child_env()        # the children's own domain: nothing reaches later tests
    p = subprocess.Popen([sys.executable, '-m', 'biped_control.run.launch_graph', '--config',
                          str(path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=env)
    try:
        victim = _own_child(p.pid, '__node:=servo_bank')
        assert victim, 'the servo process never started'
        time.sleep(1.0)
        children = _descendants(p.pid)
        os.kill(victim, signal.SIGKILL)
        text, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 1
    assert 'servo_bank died' in text
    assert len(children) >= 10
    left = _alive(children)
    assert not left, f'processes left running: {left}'


def test_a_stopped_node_is_reported_as_a_hang_not_a_success(level_file, tmp_path):
    """Processes mode: a servo stopped for good (SIGSTOP) ends the run with exit 1.

    With the reason in summary.json, after stall_timeout; not with exit 0 after 50 x duration.
    """
    import json

    import yaml
    g = _cfg(level_file, tmp_path, duration=600.0, mode='processes', bag=False,
             stall_timeout=1.5, servo_bank=False)       # one servo per drive, as in Fig. 18
    g['synergy_file'] = str(level_file)
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump({'graph': g}))
    p = subprocess.Popen([sys.executable, '-m', 'biped_control.run.launch_graph', '--config',
                          str(path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=dict(_child_env(), PYTHONUNBUFFERED='1'))
    lines = []
    reader = threading.Thread(target=lambda: lines.extend(iter(p.stdout.readline, '')))
    reader.start()
    victim = None
    try:
        victim = _own_child(p.pid, '__node:=servo_r_hip_pitch')
        assert victim, 'the servo process never started'
        end = time.monotonic() + 60               # until the launcher reports ticks walked
        while time.monotonic() < end and p.poll() is None and not any(
                ' sim, ' in ln and not ln.rstrip().endswith(' 0 ticks') for ln in lines):
            time.sleep(0.2)
        assert p.poll() is None, ''.join(lines)[-2000:]
        children = _descendants(p.pid)
        os.kill(victim, signal.SIGSTOP)
        t_stop = time.monotonic()
        p.wait(timeout=60)
        took = time.monotonic() - t_stop
        reader.join(timeout=10)
        text = ''.join(lines)
    finally:
        if victim:
            try:
                os.kill(victim, signal.SIGCONT)
            except OSError:
                pass
        if p.poll() is None:
            p.kill()
    assert took < 1.5 + 10.0, took         # stall_timeout, then at most 10 s to stop
    assert p.returncode == 1, text[-2000:]
    assert 'no progress' in text and 'Traceback' not in text, text[-2000:]
    res = json.loads(next(tmp_path.glob('*/summary.json')).read_text())
    assert res['status'] == 1 and 'no progress' in res['reason']
    time.sleep(0.5)
    assert not _alive(children), 'processes left running'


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


def test_processes_mode_walks_with_a_push_and_a_gait_change(level_file, level09_file,
                                                            tmp_path):
    """One process per node, lock-step: stamped events act at their times, as when composed.

    With the compensator in the loop (auto) the run is the composed run, bit for bit: every
    block computes a tick from that tick's stamped inputs, whatever the arrival order.
    """
    import json

    import yaml
    g = _cfg(level_file, tmp_path, duration=2.0, mode='processes', bag=True,
             synergy_library=[str(level09_file)], compensation='auto',
             push={'t': 0.6, 'body': 'trunk', 'force': [10.0, 0.0, 0.0]},
             gait_change={'t': 0.7, 'S': 0.9, 'T': Synergy.load(level09_file).period})
    g['synergy_file'] = str(level_file)
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump({'graph': g}))
    r = subprocess.run([sys.executable, '-m', 'biped_control.run.launch_graph', '--config',
                        str(path)], capture_output=True, text=True, timeout=300,
                       env=_child_env())
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    res = json.loads(next(tmp_path.glob('*/summary.json')).read_text())
    assert res['mode'] == 'processes' and res['ticks'] == 1000 and not res['fallen']
    assert res['pushes'] == [{'t': 0.6, 'body': 'trunk', 'force': [10.0, 0.0, 0.0]}]
    # 8 generators, the feedforward, the transducer block and the compensator
    times = set(res['switch_times'].values())
    assert len(res['switch_times']) == 11 and len(times) == 1
    assert times.pop() == pytest.approx(_step_boundary_after(0.7, level_file))
    assert max(res['rms_joint_error_deg'].values()) < 2.5, res['rms_joint_error_deg']
    assert res['real_time_factor'] > 0
    procs = read_run(next(tmp_path.glob('*/bag')))
    _, comp = _run({**g, 'mode': 'composed'}, tmp_path / 'composed')
    # the launcher drains the plant's last ticks into the bag for 0.3 s (launch_graph.DRAIN_S);
    # on a loaded machine one may still be late (seen once: 999 of 1001 records)
    n = len(procs['t'])
    assert len(comp['t']) == 1001 and 995 <= n <= 1001
    np.testing.assert_array_equal(procs['t'], comp['t'][:n])
    np.testing.assert_array_equal(procs['q'], comp['q'][:n])
    # dM by tick (the recorder may match the compensator's publisher a few ticks late)
    common, i, j = np.intersect1d(procs['tc'], comp['tc'], return_indices=True)
    assert len(common) > 900
    np.testing.assert_array_equal(procs['compensation'][i], comp['compensation'][j])


def test_ctrl_c_stops_every_process(level_file, tmp_path):
    """Processes mode: SIGINT to the launcher ends every node and exits 130, no traceback."""
    import yaml
    g = _cfg(level_file, tmp_path, duration=0.0, mode='processes', bag=False,
             servo_bank=False)
    g['synergy_file'] = str(level_file)
    path = tmp_path / 'graph.yaml'
    path.write_text(yaml.safe_dump({'graph': g}))
    p = subprocess.Popen([sys.executable, '-m', 'biped_control.run.launch_graph', '--config',
                          str(path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                         env=_child_env())
    try:
        assert _own_child(p.pid, '__node:=servo_frontal'), 'the servo process never started'
        time.sleep(3.0)
        children = _descendants(p.pid)
        p.send_signal(signal.SIGINT)
        text, _ = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, text[-2000:]
    assert 'interrupted' in text and 'Traceback' not in text, text[-2000:]
    assert len(children) >= 17
    left = _alive(children)
    assert not left, f'processes left running: {left}'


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


@pytest.fixture(scope='module')
def replanner_library(level_synergies, tmp_path_factory):
    """Return the index of a 2 x 2 library: S = 1, 1.05 by T = T0, 1.05 T0 about the nominal.

    The nominal itself (the session's S = 1) and three quick syntheses from its initial state
    (``synthesize_gait ... quick=True``, as ``synthesize_gait --library`` makes them).
    """
    from biped_control.plant.model import BipedModel
    from biped_control.synthesis.replanning import LibraryPoint, SynergyLibrary
    from biped_control.synthesis.synthesize import synthesize_gait
    bm = BipedModel()
    nominal = Synergy.load(level_synergies[1.0])
    T0, T1 = nominal.period, round(1.05 * nominal.period, 4)
    folder = tmp_path_factory.mktemp('replanner_library')
    pts = [LibraryPoint(1.0, T0, Path(level_synergies[1.0]), True)]
    for S, T in ((1.05, T0), (1.0, T1), (1.05, T1)):
        syn, _ = synthesize_gait(bm, 'level', S, T, y0=nominal.meta['Y0'], quick=True)
        path = folder / f'S{S:.3f}_T{T:.4f}.npz'
        syn.save(path)
        pts.append(LibraryPoint(S, T, path, bool(syn.meta['plausible'])))
    SynergyLibrary(pts, 'level').write_index(folder / 'index.json')
    return folder / 'index.json'


def test_the_replanner_reacts_to_a_push_and_returns(level_file, replanner_library, tmp_path):
    """A backward push: the replanner moves S and T (eqs. 53-57) and brings them back (eq. 45).

    A 30 N push backwards on the trunk at 1.6 s makes the external synergy deviate by more
    than the threshold (0.02 rad RMS) in the second single support after it; the replanner
    asks for a longer, slower step (eqs. 53-57: S 1.06, T 1.02 T0), chooses the nearest
    member of the library, (S, T) = (1.05, T0), switches every
    follower to it at the next step boundary and returns to (1, T0) along eq. 45 (return
    steps 4), all through stamped gait commands.  The biped is upright through the excursion
    and the return.  What the measurement says beyond this run (docs/bench/replanner.md):
    with the replanner this biped falls about 2 s after the return, where the compensating
    moments alone keep it walking; no push was found that the replanner saves.
    """
    from biped_control.synthesis.replanning import SynergyLibrary
    lib = SynergyLibrary.from_index(replanner_library)
    assert lib.coverage().complete
    cfg = _cfg(level_file, tmp_path, duration=4.6, bag=False,
               push={'t': 1.6, 'body': 'trunk', 'force': [-30.0, 0.0, 0.0]},
               replanner={'library': str(replanner_library), 'threshold': 0.02})
    res = run_composed(cfg, log=lambda *a: None)
    assert not res['fallen']
    rec = res['replanner']
    assert rec['counters']['rejected_messages'] == 0 and rec['counters']['late_commands'] == 0
    assert rec['coverage']['available'] == 4
    cmds = rec['commands']
    T0 = Synergy.load(level_file).period
    moved = [(c['S'], c['T']) for c in cmds[:-1]]
    assert moved and all((S, T) != (1.0, T0) for S, T in moved)
    assert any(S != 1.0 for S, _ in moved)
    assert (cmds[-1]['S'], cmds[-1]['T']) == (1.0, T0) and cmds[-1]['lambda'] > 0
    dec = rec['decisions'][-1]
    assert dec['p_a'][0] > 1.0 and dec['p_a'][1] > T0            # eqs. 53-57: longer, slower
    # each command sent ahead of its stamp, each switch at a step boundary after it
    for c in cmds:
        assert c['sent'] < c['stamp'] < c['t_switch']
    for a, b in zip(cmds, cmds[1:]):
        assert b['stamp'] > a['t_switch']
    assert cmds[0]['t_switch'] == pytest.approx(_step_boundary_after(cmds[0]['stamp'],
                                                                     level_file))
    # every follower (8 generators, the feedforward, the transducer block, the compensator)
    # made the last switch, back to the nominal, before the end of the run
    assert len(res['switch_times']) == 11
    assert all(t == pytest.approx(cmds[-1]['t_switch']) for t in res['switch_times'].values())
    assert cmds[-1]['t_switch'] + T0 / 2 < 4.6
