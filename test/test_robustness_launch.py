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

"""Bad files, keys and parameters end in one line and exit 2; a hung graph says so.

launch_graph's main() and the nodes' main() run in this process (no child to start), so each
case costs milliseconds, except the hung composed graph (about 3 s).
"""

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from biped_control.run import launch_graph
from biped_control.run.graph_config import load_graph_config
from biped_control.run.launch_graph import _switch_times, main, ProgressWatch
from biped_control.nodes.cdr import cdr_stamp_ns
from biped_control.run.summary import run_folder
from biped_control.params import ConfigError, default_config_path, load_limits


def _graph_file(tmp_path, synergy_file, **kw):
    data = yaml.safe_load(default_config_path('graph.yaml').read_text())
    data['graph'].update(synergy_file=str(synergy_file), out=str(tmp_path / 'runs'), **kw)
    p = tmp_path / 'graph.yaml'
    p.write_text(yaml.safe_dump(data))
    return p


def _bad_npz(tmp_path, synergy_file, kind):
    """Return a synergy file that is truncated, not a zip, or holds NaN accelerations."""
    p = tmp_path / f'{kind}.npz'
    raw = Path(synergy_file).read_bytes()
    if kind == 'truncated':
        p.write_bytes(raw[:len(raw) // 2])
    elif kind == 'garbage':
        p.write_bytes(b'PK\x03\x04' + b'\x00' * 100)
    else:
        with np.load(synergy_file) as z:
            arrays = {k: z[k] for k in z.files}
        arrays['ddphi'] = arrays['ddphi'] * np.nan
        np.savez(p, **arrays)
    return p


@pytest.mark.parametrize('case', ['durration', 'push_key', 'control_period', 'truncated',
                                  'garbage', 'nan', 'out_file', 'push_body', 'push_force',
                                  'gait_change', 'duration_arg'])
def test_bad_graph_inputs_exit_2_with_one_line(case, tmp_path, synergy_file, capsys):
    """Each bad input: exit 2, one line naming it, no traceback, no run started."""
    kw, argv, expect = {}, [], case
    if case == 'durration':
        kw['durration'] = 3.0
    elif case == 'push_key':
        kw['push'] = {'t': 1.0, 'body': 'trunk', 'force': [1.0, 0.0, 0.0], 'duraton': 1}
        expect = 'duraton'
    elif case == 'control_period':
        kw['control_period'] = 0.0015
        expect = 'integer multiple'
    elif case in ('truncated', 'garbage', 'nan'):
        synergy_file = _bad_npz(tmp_path, synergy_file, case)
        expect = case + '.npz'
    elif case == 'out_file':
        (tmp_path / 'afile').write_text('x')
        expect = 'not a directory'
    elif case == 'push_body':
        kw['push'] = {'t': 1.0, 'body': 'tail', 'force': [1.0, 0.0, 0.0]}
        expect = "no body 'tail'"
    elif case == 'push_force':
        kw['push'] = {'t': 1.0, 'body': 'trunk', 'force': [1e9, 0.0, 0.0]}
        expect = 'max_push_force'
    elif case == 'gait_change':
        kw['gait_change'] = {'t': 1.0, 'S': 0.7, 'T': 1.0}
        expect = 'no synergy for S=0.7'
    elif case == 'duration_arg':
        argv, expect = ['--duration', 'nan'], '--duration'
    path = _graph_file(tmp_path, synergy_file, **kw)
    if case == 'out_file':
        data = yaml.safe_load(path.read_text())
        data['graph']['out'] = str(tmp_path / 'afile')
        path.write_text(yaml.safe_dump(data))
    assert main(['--config', str(path)] + argv) == 2
    err = capsys.readouterr().err
    assert expect in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / 'runs').exists()


def test_run_folders_of_one_second_differ_and_limits_load(tmp_path):
    """Two launches in the same second get two folders; the limits section of biped.yaml."""
    a, b = run_folder(str(tmp_path)), run_folder(str(tmp_path))
    assert a != b and a.is_dir() and b.is_dir()
    lim = load_limits()
    assert lim.max_torque > 260 and lim.max_push_force >= 1000
    with pytest.raises(ConfigError, match='limits'):
        load_limits(_write(tmp_path / 'b.yaml', {'body': {}}))


def _write(p, data):
    p.write_text(yaml.safe_dump(data))
    return p


def test_diagnostics_values_and_bad_stamps_never_raise():
    """Non-numeric switch_time values are skipped; a bag stamp before 0 is refused."""
    d = {'fg_l_knee': {'switch_time': 'abc'}, 'fg_r_knee': {'switch_time': '1.5'},
         'x': {'switch_time': 'nan'}, 'y': {'switch_time': None}, 'z': {}}
    assert _switch_times(d) == {'fg_r_knee': 1.5}
    good = b'\x00\x01\x00\x00' + (3).to_bytes(4, 'little') + (5).to_bytes(4, 'little')
    neg = b'\x00\x01\x00\x00' + (-3).to_bytes(4, 'little', signed=True) + bytes(4)
    big = b'\x00\x01\x00\x00' + bytes(4) + (2 * 10 ** 9).to_bytes(4, 'little')
    assert cdr_stamp_ns(good) == 3_000_000_005
    assert cdr_stamp_ns(neg) is None and cdr_stamp_ns(big) is None
    assert cdr_stamp_ns(b'\x00') is None


def test_progress_watch_times_out():
    """The start-up limit before the first tick, the stall limit after it."""
    w = ProgressWatch(1.0, startup_s=0.0)
    assert 'made no tick' in w.check(None)
    w = ProgressWatch(1.0)
    assert w.check(5) is None
    w.t_last -= 2.0
    assert 'no tick for 1 s at tick 5' in w.check(5)


def test_graph_file_keys_are_checked(tmp_path, synergy_file):
    """stall_timeout is a key of its own; a top-level key besides graph is an error."""
    p = _graph_file(tmp_path, synergy_file, stall_timeout=5.0)
    assert load_graph_config(str(p))['stall_timeout'] == 5.0
    data = yaml.safe_load(p.read_text())
    data['grpah'] = {}
    p.write_text(yaml.safe_dump(data))
    with pytest.raises(ConfigError, match='grpah'):
        load_graph_config(str(p))


@pytest.mark.ros
def test_a_hung_composed_graph_says_so_and_writes_its_summary(tmp_path, synergy_file,
                                                              monkeypatch, capfd):
    """One servo never answers: exit 1 after stall_timeout, the reason names the drive."""
    from biped_control.nodes import joint_servo
    real = joint_servo.JointServo.on_state

    def mute(self, msg):
        if self.joint != 'r_knee':
            real(self, msg)
    monkeypatch.setattr(joint_servo.JointServo, 'on_state', mute)
    monkeypatch.setattr(launch_graph, 'summarize', lambda *a: None)    # no plots needed
    path = _graph_file(tmp_path, synergy_file, duration=1.0, stall_timeout=1.0, bag=True,
                       servo_bank=False)            # a servo per drive: one of them is mute
    assert main(['--config', str(path)]) == 1
    out = capfd.readouterr().out
    assert 'no progress' in out and "['r_knee']" in out, out
    run = next((tmp_path / 'runs').iterdir())
    res = json.loads((run / 'summary.json').read_text())
    assert res['status'] == 1 and 'no progress' in res['reason'] and res['ticks'] == 0
    assert (run / 'bag' / 'metadata.yaml').exists()          # the bag is readable


@pytest.mark.ros
@pytest.mark.parametrize('value, why', [('abc', 'bandwidth_hz'), ('50.0', 'bandwidth_hz')])
def test_bad_parameter_at_start_up_is_one_line(value, why, synergy_file, capsys):
    """-p bandwidth_hz:=abc (a string for a double) or out of range: exit 2, one line."""
    from biped_control.nodes import joint_servo
    assert joint_servo.main(['--ros-args', '-p', f'synergy_file:={synergy_file}', '-p',
                             'joint:=l_knee', '-p', f'bandwidth_hz:={value}']) == 2
    err = capsys.readouterr().err
    assert why in err and 'Traceback' not in err and len(err.strip().splitlines()) == 1, err


@pytest.mark.ros
def test_construction_only_parameters_are_read_only(rclpy_context, synergy_file):
    """bandwidth_hz, zeta, tau_a ... cannot be set at run time; the refusal says so."""
    from rclpy.parameter import Parameter

    from biped_control.nodes.joint_servo import JointServo
    sv = JointServo(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file)), Parameter('joint', value='r_knee')])
    for name, v in (('bandwidth_hz', 6.0), ('frontal_bandwidth_hz', 2.0), ('zeta', 1.0),
                    ('tau_a', 0.05), ('tau_max', 300.0), ('joint', 'l_knee')):
        res = sv.set_parameters([Parameter(name, value=v)])[0]
        assert not res.successful, name
    assert sv.p['bandwidth_hz'] == 6.0
    sv.destroy_node()


def test_bad_biped_yaml_exits_2_in_one_line(tmp_path, synergy_file, monkeypatch, capsys):
    """A wrong value in config/biped.yaml (composed mode): exit 2 naming the key."""
    from biped_control import params
    raw = yaml.safe_load(default_config_path('biped.yaml').read_text())
    raw['simulation']['timestep'] = -1.0
    bad = _write(tmp_path / 'biped.yaml', raw)
    real = params.default_config_path
    monkeypatch.setattr(params, 'default_config_path',
                        lambda name='biped.yaml': bad if name == 'biped.yaml' else real(name))
    assert main(['--config', str(_graph_file(tmp_path, synergy_file))]) == 2
    err = capsys.readouterr().err
    assert 'simulation.timestep' in err and 'Traceback' not in err, err


@pytest.mark.ros
def test_a_bag_with_a_stamp_before_0_stays_readable(tmp_path):
    """A bag time before 0 is clamped by BagWriter (rosbags' uint64), not raised."""
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from biped_control.run.recording import BagWriter, read_run
    m = JointState(name=['a'], position=[1.0], velocity=[0.0], effort=[0.0])
    m.header.stamp.sec = -5
    bag = BagWriter(tmp_path / 'bag')
    bag.write('joint_states', -5_000_000_000, serialize_message(m))
    bag.close()
    assert (tmp_path / 'bag' / 'metadata.yaml').exists()
    assert len(read_run(tmp_path / 'bag')['t']) == 1
