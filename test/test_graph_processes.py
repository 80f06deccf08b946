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

"""The graph of Fig. 18 with one process per node: walks as composed, dead and hung nodes, Ctrl-C.

(Split from test_graph.py, whose helpers it uses, so that the two run on different workers.)
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from biped_control.run.recording import read_run
from biped_control.synthesis.synergy import Synergy
from test_graph import _cfg, _run, _step_boundary_after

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
    Before, the processes' niceness (background_nice of config/graph.yaml) is checked.
    The stopped servo is the bank of the default graph (13 node processes; the graph of one
    servo per drive, 20, is started and ended in test_ctrl_c_stops_every_process).
    """
    import json

    import yaml
    g = _cfg(level_file, tmp_path, duration=600.0, mode='processes', bag=False,
             stall_timeout=1.5)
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
        victim = _own_child(p.pid, '__node:=servo_bank')
        assert victim, 'the servo process never started'
        end = time.monotonic() + 60               # until the launcher reports ticks walked
        while time.monotonic() < end and p.poll() is None and not any(
                ' sim, ' in ln and not ln.rstrip().endswith(' 0 ticks') for ln in lines):
            time.sleep(0.2)
        assert p.poll() is None, ''.join(lines)[-2000:]
        children = _descendants(p.pid)
        # background_nice (config/graph.yaml: 10): the windows' publishers wait for a core,
        # the control chain does not, the launcher (recorder, scenario) in between
        nice = {n: os.getpriority(os.PRIO_PROCESS, _own_child(p.pid, f'__node:={n}'))
                for n in ('fg_l_knee', 'load_feedforward', 'servo_bank', 'plant_simulator',
                          'compensator')}
        assert nice == {'fg_l_knee': 10, 'load_feedforward': 10, 'servo_bank': 0,
                        'plant_simulator': 0, 'compensator': 0}, nice
        assert os.getpriority(os.PRIO_PROCESS, p.pid) == 5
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
