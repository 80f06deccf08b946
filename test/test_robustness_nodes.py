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

"""Every subscription of every node, flooded with malformed messages and sequence attacks.

The messages go straight into the subscription callbacks (the same code DDS calls, without
its latency), so a few hundred of each kind cost little: each node must not raise, must
count every one, must keep its last good data (the next good message gives the same output
as in a node that never saw the flood), must never publish NaN or inf, and its stores keyed
by stamp must stay bounded.  ``FLOOD`` copies of each kind (10,000 with ``-m slow`` and
``BIPED_FLOOD=10000``).
"""

from array import array
import copy
import math
import os

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
import numpy as np
import pytest
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import JointTrajectory

from biped_control.plant.model import COORDS
from biped_control.nodes.common import STORE_MAX, TickSequence, valid_stamp_ns
from biped_control.nodes.compensator import CompensatorNode
from biped_control.nodes.function_generator import FunctionGenerator
from biped_control.nodes.joint_servo import JointServo, WINDOWS
from biped_control.nodes.load_feedforward import LoadFeedforward
from biped_control.nodes.plant_simulator import MAX_PENDING_PUSHES, PlantSimulator
from biped_control.nodes.programs import FEEDBACK_FIELDS
from biped_control.nodes.transducer_feedback import TransducerFeedback
from biped_control.synthesis.synergy import Synergy

pytestmark = pytest.mark.ros

FLOOD = int(os.environ.get('BIPED_FLOOD', '30'))
PERIOD_NS = 2_000_000
PADS = ['l_A', 'l_B', 'l_C', 'r_A', 'r_B', 'r_C']
BAD_FLOATS = (float('nan'), float('inf'), -float('inf'), 1e308)


class Sink:
    """Stands in for a publisher: checks every message published for NaN and inf."""

    def __init__(self):
        """Start with nothing published."""
        self.count, self.bad, self.last = 0, [], None

    def publish(self, msg) -> None:
        """Record ``msg`` (a copy) and whether it holds a non-finite number."""
        self.count += 1
        vals = []
        if isinstance(msg, JointState):
            vals = list(msg.position) + list(msg.velocity) + list(msg.effort)
        elif isinstance(msg, JointTrajectory):
            for p in msg.points:
                vals += list(p.positions) + list(p.velocities) + list(p.accelerations) \
                    + list(p.effort)
        if not all(math.isfinite(v) for v in vals):
            self.bad.append(msg)
        self.last = copy.deepcopy(msg)

    def get_subscription_count(self) -> int:
        """Pretend one reader (the plant publishes its sensors only while read)."""
        return 1


def _stamp(msg, ns=None, sec=None, nanosec=None):
    """Set a header stamp from ns, or raw sec / nanosec (which may be invalid)."""
    if ns is not None:
        sec, nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    msg.header.stamp.sec, msg.header.stamp.nanosec = int(sec), int(nanosec)
    return msg


def _bad_stamps(good, now_ns):
    """Yield copies of ``good`` with a negative, an invalid-nanosec and a far-future stamp."""
    yield 'negative stamp', _stamp(copy.deepcopy(good), sec=-1, nanosec=0)
    yield 'nanosec >= 1e9', _stamp(copy.deepcopy(good), sec=0, nanosec=1_500_000_000)
    yield 'far future', _stamp(copy.deepcopy(good), ns=now_ns + 10 ** 15)


def _bad_vectors(good, fields, names_field='name'):
    """Yield malformed variants of a named-vector message (JointState)."""
    n = len(getattr(good, names_field))
    for f in fields:
        for v in BAD_FLOATS:
            m = copy.deepcopy(good)
            vals = list(getattr(m, f))
            vals[0] = v
            setattr(m, f, vals)
            yield f'{f}={v}', m
        m = copy.deepcopy(good)
        setattr(m, f, list(getattr(m, f))[:n - 1])
        yield f'short {f}', m
        m = copy.deepcopy(good)
        setattr(m, f, array('d', [0.0]) * 100_000)
        yield f'100000 {f}', m
    m = copy.deepcopy(good)
    for f in fields:
        setattr(m, f, [])
    setattr(m, names_field, [])
    yield 'empty', m
    m = copy.deepcopy(good)
    setattr(m, names_field, ['bogus'] + list(getattr(m, names_field))[1:])
    yield 'unknown name', m
    m = copy.deepcopy(good)
    names = list(getattr(m, names_field))
    setattr(m, names_field, [names[1]] + names[1:])
    yield 'duplicate name', m


def _flood(node, callback, variants, counters=None):
    """Feed FLOOD copies of every variant; return (counted events, messages sent).

    Fails naming the first variant whose messages were not each counted once.
    """
    keys = counters or [k for k in node.counters]
    total = sent = 0
    for what, msg in variants:
        before = sum(node.counters.get(k, 0) for k in keys)
        for _ in range(FLOOD):
            callback(msg)
        counted = sum(node.counters.get(k, 0) for k in keys) - before
        assert counted == FLOOD, f'{what}: {counted} of {FLOOD} counted'
        total, sent = total + counted, sent + FLOOD
    return total, sent


def _state(syn, ns, dq=0.0):
    t = ns / 1e9
    return _stamp(JointState(name=list(COORDS), position=list(map(float, syn.evaluate(t))),
                             velocity=[float(v) + dq for v in syn.evaluate(t, 1)],
                             effort=[0.0] * 8), ns=ns)


@pytest.fixture
def servo_kit(rclpy_context, synergy_file):
    """Return a function making a servo fed with its windows, and the windows' messages."""
    over = [Parameter('synergy_file', value=str(synergy_file)),
            Parameter('joint', value='l_knee')]
    fg = FunctionGenerator(context=rclpy_context, parameter_overrides=over)
    ff = LoadFeedforward(context=rclpy_context, parameter_overrides=over[:1])
    prog, ffw = fg.window_at(0.0), ff.window_at(0.0)
    made = [fg, ff]

    def make(**params):
        sv = JointServo(context=rclpy_context, parameter_overrides=over + [
            Parameter(k, value=v) for k, v in params.items()])
        sv.cmd = Sink()
        sv.on_program(prog)
        sv.on_feedforward(ffw)
        made.append(sv)
        return sv
    yield make, prog, ffw
    for n in made:
        n.destroy_node()


def test_servo_joint_states_flood_and_sequence_attacks(servo_kit, synergy_file):
    """Bad values, lengths, names and stamps, duplicates, conflicts, late and early ticks."""
    syn = Synergy.load(synergy_file)
    make, _, _ = servo_kit
    sv, ref = make(), make()
    for k in range(5):
        sv.on_state(_state(syn, k * PERIOD_NS))
        ref.on_state(_state(syn, k * PERIOD_NS))
    assert sv.ticks == 5
    torque, answers = sv.demand, sv.cmd.count
    good = _state(syn, 5 * PERIOD_NS)
    bad = list(_bad_vectors(good, ('position', 'velocity')))
    bad += list(_bad_stamps(good, 4 * PERIOD_NS))
    late = _state(syn, 0)                                   # a tick already answered
    repeat = _state(syn, 4 * PERIOD_NS)                     # the last tick again
    conflict = _state(syn, 4 * PERIOD_NS, dq=0.5)           # ... with other values
    counted, sent = _flood(sv, sv.on_state, bad + [('late', late), ('repeat', repeat),
                                                   ('conflict', conflict)])
    assert counted == sent
    assert sv.counters['late_states'] == FLOOD and sv.counters['repeated_ticks'] == FLOOD
    assert sv.counters['conflicting_states'] == FLOOD and sv.counters['early_states'] == FLOOD
    assert sv.ticks == 5 and sv.demand == torque       # no other answer
    assert sv.cmd.count == answers + 2 * FLOOD               # repeated ticks: the same answer
    assert not sv.cmd.bad
    sv.on_state(good)
    ref.on_state(good)
    assert sv.ticks == 6 and sv.demand == ref.demand


def test_servo_program_feedforward_and_compensation_floods(servo_kit, synergy_file):
    """Bad windows (stale, far future, NaN, 1e308, short) never replace the good ones."""
    syn = Synergy.load(synergy_file)
    make, prog, ffw = servo_kit
    sv, ref = make(sync_compensation=True), make(sync_compensation=True)
    for node in (sv, ref):
        for k in (0, 4):
            node.on_state(_state(syn, k * PERIOD_NS))
            dm = _stamp(JointState(name=list(COORDS), effort=[1.0] * 8), ns=k * PERIOD_NS)
            node.on_compensation(dm)                         # answered once its dM is in
    assert sv.ticks == 2
    # windows: stale (it ends before the tick answered), far future, bad values, shapes
    stale = copy.deepcopy(prog)
    stale.points = stale.points[:2]
    stale.points[1].time_from_start = Duration(sec=0, nanosec=1000)
    _stamp(stale, ns=0)
    sv.on_state(_state(syn, 5 * PERIOD_NS))                  # waits for its dM
    variants = [('stale', stale)] + list(_bad_stamps(prog, 0))
    for v in BAD_FLOATS:
        m = copy.deepcopy(prog)
        m.points[3].positions = [v]
        variants.append((f'position {v}', m))
        m = copy.deepcopy(prog)
        m.points[3].velocities = [v]
        variants.append((f'velocity {v}', m))
    m = copy.deepcopy(prog)
    m.points = m.points[:1]
    variants.append(('one point', m))
    m = copy.deepcopy(prog)
    m.points[2].positions = [0.0, 0.0]
    variants.append(('two columns', m))
    m = copy.deepcopy(prog)
    m.joint_names = ['r_knee']
    variants.append(('other joint', m))
    counted, sent = _flood(sv, sv.on_program, variants, ['rejected_messages'])
    assert counted == sent
    ff_variants = [(w, _retarget(m, ffw)) for w, m in variants if w != 'other joint']
    m = copy.deepcopy(ffw)
    m.joint_names = ['l_knee'] + list(m.joint_names)[1:]
    ff_variants.append(('duplicate name', m))
    counted, sent = _flood(sv, sv.on_feedforward, ff_variants, ['rejected_messages'])
    assert counted == sent
    assert len(sv.program_stores[sv.joint].by_start) <= WINDOWS \
        and len(sv.feedforward_stores[sv.joint].by_start) <= WINDOWS
    # compensation: bad values, names, stamps; future stamps beyond the horizon not kept
    good_dm = _stamp(JointState(name=list(COORDS), effort=[2.0] * 8), ns=5 * PERIOD_NS)
    bad = list(_bad_vectors(good_dm, ('effort',))) + list(_bad_stamps(good_dm, 0))
    counted, sent = _flood(sv, sv.on_compensation, bad)
    assert counted == sent
    for k in range(3 * STORE_MAX):                           # a flood of near-future dMs
        sv.on_compensation(_stamp(copy.deepcopy(good_dm), ns=(k + 10) * PERIOD_NS))
    assert len(sv.join.tables['dM']) <= STORE_MAX
    sv.on_compensation(good_dm)
    ref.on_state(_state(syn, 5 * PERIOD_NS))
    ref.on_compensation(good_dm)
    assert sv.ticks == ref.ticks == 3 and sv.demand == ref.demand
    assert not sv.cmd.bad


def _retarget(prog_msg, ffw):
    """Return the feedforward analogue of a malformed program message."""
    m = copy.deepcopy(ffw)
    m.header.stamp = prog_msg.header.stamp
    n = len(prog_msg.points)
    m.points = m.points[:n]
    for p, q in zip(m.points, prog_msg.points):
        p.time_from_start = q.time_from_start
        if len(q.positions) == 1 and not (math.isfinite(q.positions[0])
                                          and abs(q.positions[0]) < 1e3):
            p.positions = [q.positions[0]] + list(p.positions)[1:]
        if len(q.velocities) == 1 and not (math.isfinite(q.velocities[0])
                                           and abs(q.velocities[0]) < 1e3):
            p.velocities = [q.velocities[0]] + list(p.velocities)[1:]
        if len(q.positions) == 2:
            p.positions = list(p.positions)[:3]
    return m


def test_program_publishers_refuse_bad_clock_and_gait_commands(rclpy_context, synergy_file,
                                                               synergy09_file):
    """Negative /clock, nanosec >= 1e9, NaN, unknown (S, T), stamps before the clock."""
    over = [Parameter('synergy_file', value=str(synergy_file)),
            Parameter('synergy_library', value=str(synergy09_file))]
    nodes = [FunctionGenerator(context=rclpy_context, parameter_overrides=over + [
        Parameter('joint', value='r_knee')]), LoadFeedforward(context=rclpy_context,
                                                              parameter_overrides=over)]
    for n in nodes:
        n.pub = Sink()
        good = Clock()
        good.clock.sec = 1
        n.program_clock.on_clock(good)
        published = n.pub.count
        neg, big = Clock(), Clock()
        neg.clock.sec = -5
        big.clock.nanosec = 2_000_000_000
        counted, sent = _flood(n, n.program_clock.on_clock, [('neg', neg), ('big', big)])
        assert counted == sent and n.pub.count == published
        assert n.program_clock.now_ns == 1_000_000_000
        n.program_clock.on_clock(good)                       # a repeated /clock: the stall
        assert n.pub.count == published + 1                  # re-publishes the window
        variants = []
        for S, T in ((float('nan'), 1.0), (1.0, float('inf')), (7.0, 1.0)):
            v = Vector3Stamped()
            v.vector.x, v.vector.y = S, T
            variants.append(('bad S, T', _stamp(v, ns=2_000_000_000)))
        v = Vector3Stamped()
        v.vector.x, v.vector.y = 0.9, 1.0
        variants.append(('past', _stamp(copy.deepcopy(v), ns=500_000_000)))
        variants += list(_bad_stamps(v, 0))[:2]
        counted, sent = _flood(n, n.on_gait_command if hasattr(n, 'on_gait_command')
                               else (lambda m, n=n: _switch(n, m)), variants)
        assert counted == sent
        assert len(n.schedule.segments) == 1 and n.switch_time is None
        assert not n.pub.bad
        n.destroy_node()


def _switch(node, msg):
    from biped_control.nodes.programs import switch_to
    switch_to(node, msg)


def _forces(ns, values=(300.0, 200.0, 200.0, 0.0, 0.0, 0.0)):
    return _stamp(JointState(name=list(PADS), effort=list(values)), ns=ns)


def test_transducer_block_floods(rclpy_context, synergy_file):
    """foot_forces and joint_states: every bad message counted; no -inf; bounded store."""
    syn = Synergy.load(synergy_file)
    over = [Parameter('synergy_file', value=str(synergy_file)), Parameter('sync', value=True)]
    tf, ref = (TransducerFeedback(context=rclpy_context, parameter_overrides=over)
               for _ in range(2))
    for n in (tf, ref):
        n.pub = Sink()
        for k in (0, 1):
            n.on_forces(_forces(k * PERIOD_NS))
            n.on_state(_state(syn, k * PERIOD_NS))
    assert tf.ticks == 2
    good = _forces(2 * PERIOD_NS)
    bad = list(_bad_vectors(good, ('effort',))) + list(_bad_stamps(good, 0))
    counted, sent = _flood(tf, tf.on_forces, bad)
    assert counted == sent
    for k in range(3 * STORE_MAX):
        tf.on_forces(_forces((k + 10) * PERIOD_NS))
    assert len(tf.join.tables['forces']) <= STORE_MAX
    state = _state(syn, 2 * PERIOD_NS)
    bad = list(_bad_vectors(state, ('position', 'velocity')))
    bad += [('late', _state(syn, 0))] + list(_bad_stamps(state, 0))
    counted, sent = _flood(tf, tf.on_state, bad,
                           ['rejected_messages', 'late_states', 'early_states'])
    assert counted == sent
    for n in (tf, ref):
        n.on_forces(good)
        n.on_state(state)
    assert tf.ticks == ref.ticks == 3
    assert list(tf.pub.last.effort) == list(ref.pub.last.effort)
    assert not tf.pub.bad
    for n in (tf, ref):
        n.destroy_node()


def _imu(ns, wy=0.1):
    m = Imu()
    m.orientation.w = 1.0
    m.angular_velocity.y = wy
    return _stamp(m, ns=ns)


def _feedback(ns, loaded=1.0):
    return _stamp(JointState(name=list(FEEDBACK_FIELDS),
                             effort=[1.0, 2.0, 0.1, 0.2, 0.01, 0.02, loaded]), ns=ns)


def test_compensator_floods(rclpy_context, synergy_file):
    """imu, transducer_feedback, joint_states: counted, last good data kept, bounded."""
    syn = Synergy.load(synergy_file)
    over = [Parameter('synergy_file', value=str(synergy_file)), Parameter('sync', value=True)]
    cn, ref = (CompensatorNode(context=rclpy_context, parameter_overrides=over)
               for _ in range(2))
    for n in (cn, ref):
        n.pub = Sink()
        for k in (0, 1):
            n.on_imu(_imu(k * PERIOD_NS))
            n.on_feedback(_feedback(k * PERIOD_NS))
            n.on_state(_state(syn, k * PERIOD_NS))
    assert cn.ticks == 2
    imu = _imu(2 * PERIOD_NS)
    bad = []
    for v in BAD_FLOATS:
        m = copy.deepcopy(imu)
        m.angular_velocity.x = v
        bad.append((f'gyro {v}', m))
        m = copy.deepcopy(imu)
        m.orientation.w = v
        bad.append((f'quat {v}', m))
    m = copy.deepcopy(imu)
    m.orientation.w = 0.0
    bad += [('zero quaternion', m)] + list(_bad_stamps(imu, 0))[:2]
    counted, sent = _flood(cn, cn.on_imu, bad)
    assert counted == sent
    fb = _feedback(2 * PERIOD_NS)
    bad = list(_bad_vectors(fb, ('effort',))) + list(_bad_stamps(fb, 0))
    counted, sent = _flood(cn, cn.on_feedback, bad)
    assert counted == sent
    state = _state(syn, 2 * PERIOD_NS)
    bad = list(_bad_vectors(state, ('position', 'velocity')))
    bad += [('late', _state(syn, 0))] + list(_bad_stamps(state, 0))
    counted, sent = _flood(cn, cn.on_state, bad,
                           ['rejected_messages', 'late_states', 'early_states'])
    assert counted == sent
    for k in range(3 * STORE_MAX):
        cn.on_imu(_imu((k + 10) * PERIOD_NS))
    assert all(len(t) <= STORE_MAX for t in cn.join.tables.values())
    for n in (cn, ref):
        n.on_imu(imu)
        n.on_feedback(fb)
        n.on_state(state)
    assert cn.ticks == ref.ticks == 3
    assert list(cn.pub.last.effort) == list(ref.pub.last.effort)
    assert not cn.pub.bad
    for n in (cn, ref):
        n.destroy_node()


def _plant(ctx, synergy_file, **params):
    p = PlantSimulator(context=ctx, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file))] + [
        Parameter(k, value=v) for k, v in params.items()])
    p._first.cancel()
    if p._kick is not None:
        p._kick.cancel()
    for a in ('pub_clock', 'pub_forces', 'pub_imu', 'pub_pose', 'pub_state'):
        setattr(p, a, Sink())
    p.publish_tick()
    return p


def _commands(plant, loads, ns):
    for k, d in enumerate(COORDS):
        plant.on_command(_stamp(JointState(name=[d], effort=[float(loads[k])]), ns=ns))


def test_a_publisher_too_many_on_joint_commands_stops_the_run_named(rclpy_context,
                                                                    synergy_file):
    """command_publishers = 1 and a second publisher: the plant stops, names both, exits 5."""
    from rclpy.node import Node

    from biped_control.nodes.common import make_executor, QOS_CONTROL
    from biped_control.nodes.plant_simulator import INTERFERENCE_STATUS
    syn = Synergy.load(synergy_file)
    loads = np.asarray(syn.loads[0], float)
    pl = _plant(rclpy_context, synergy_file, command_publishers=1)
    servo = Node('servo_bank', context=rclpy_context)
    rogue = Node('rogue_tool', context=rclpy_context)
    pubs = [n.create_publisher(JointState, 'joint_commands', QOS_CONTROL) for n in (servo,)]
    ex = make_executor(rclpy_context)
    for n in (pl, servo, rogue):
        ex.add_node(n)
    try:
        for _ in range(20):                       # one expected publisher: the run goes on
            ex.spin_once(timeout_sec=0.05)
        assert pl.check_command_publishers() and pl.interference is None
        _commands(pl, loads, 0)
        assert pl.tick == 1
        pubs.append(rogue.create_publisher(JointState, 'joint_commands', QOS_CONTROL))
        for _ in range(100):
            ex.spin_once(timeout_sec=0.05)
            if not pl.check_command_publishers():
                break
        assert pl.interference is not None, 'the second publisher was not seen'
        assert 'rogue_tool' in pl.interference and 'servo_bank' in pl.interference
        assert pl.counters['extra_command_publishers'] == 1
        assert pl.done.done() and pl.done.result() == INTERFERENCE_STATUS
        _commands(pl, loads, PERIOD_NS)           # no more stepping
        assert pl.tick == 1 and pl.finished
        assert pl.result()['interference'] == pl.interference
    finally:
        for n in (pl, servo, rogue):
            ex.remove_node(n)
            n.destroy_node()


def test_plant_joint_commands_and_push_floods(rclpy_context, synergy_file):
    """Bad torques (NaN, 1e308, beyond the limit), names, stamps; conflicts; bad pushes."""
    syn = Synergy.load(synergy_file)
    loads = np.asarray(syn.loads[0], float)
    pl, ref = _plant(rclpy_context, synergy_file), _plant(rclpy_context, synergy_file)
    for n in (pl, ref):
        _commands(n, loads, 0)
    assert pl.tick == 1
    good = _stamp(JointState(name=['l_knee', 'r_knee'], effort=[1.0, 2.0]), ns=PERIOD_NS)
    bad = list(_bad_vectors(good, ('effort',)))
    m = copy.deepcopy(good)
    m.effort = [1.0, 1e5]                                    # beyond limits.max_torque
    bad += [('beyond the limit', m)] + list(_bad_stamps(good, PERIOD_NS))
    counted, sent = _flood(pl, pl.on_command, bad, ['rejected_messages', 'stale_commands'])
    assert counted == sent and pl.tick == 1 and not pl.pending
    # a second publisher on joint_commands: its torques for a tick already commanded
    _commands(pl, loads, PERIOD_NS)
    _commands(ref, loads, PERIOD_NS)
    rogue = _stamp(JointState(name=['l_knee'], effort=[99.0]), ns=PERIOD_NS)
    counted, sent = _flood(pl, pl.on_command, [('rogue', rogue)], ['conflicting_commands'])
    assert counted == sent
    # pushes: unknown body, NaN, beyond the limit, bad stamps; far-ahead ones bounded
    w = WrenchStamped()
    w.header.frame_id = 'trunk'
    w.wrench.force.x = 10.0
    bad = []
    for body in ('tail', '', 'world'):
        m = copy.deepcopy(w)
        m.header.frame_id = body
        bad.append((f'body {body!r}', m))
    for v in BAD_FLOATS + (1e9,):
        m = copy.deepcopy(w)
        m.wrench.force.y = v
        bad.append((f'force {v}', m))
    bad += list(_bad_stamps(w, 0))[:2]
    counted, sent = _flood(pl, pl.on_push, bad, ['rejected_messages'])
    assert counted == sent and pl.counters['pushes'] == 0
    for k in range(3 * MAX_PENDING_PUSHES):
        pl.on_push(_stamp(copy.deepcopy(w), ns=10 ** 12 + k))
    assert len(pl.pushes_due) == MAX_PENDING_PUSHES
    assert pl.counters['dropped_pushes'] == 2 * MAX_PENDING_PUSHES
    _commands(pl, loads, 2 * PERIOD_NS)
    _commands(ref, loads, 2 * PERIOD_NS)
    assert pl.tick == ref.tick == 3
    assert list(pl.pub_state.last.position) == list(ref.pub_state.last.position)
    assert not pl.pub_state.bad and not pl.unstable
    for n in (pl, ref):
        n.destroy_node()


def test_realtime_plant_refuses_commands_from_the_future(rclpy_context, synergy_file):
    """Realtime: a command stamped far ahead would make the drive's real ones stale."""
    pl = _plant(rclpy_context, synergy_file, mode='realtime')
    far = _stamp(JointState(name=['l_knee'], effort=[50.0]), ns=10 ** 13)
    counted, sent = _flood(pl, pl.on_command, [('far future', far)], ['early_commands'])
    assert counted == sent
    pl.on_command(_stamp(JointState(name=['l_knee'], effort=[5.0]), ns=0))
    assert pl.newest[COORDS.index('l_knee')] == 5.0 and pl.counters['stale_commands'] == 0
    pl.destroy_node()


def test_plant_reports_an_unstable_simulation(rclpy_context, synergy_file):
    """A force MuJoCo cannot integrate (below the plant's input limit check): reported."""
    syn = Synergy.load(synergy_file)
    loads = np.asarray(syn.loads[0], float)
    pl = _plant(rclpy_context, synergy_file, exit_when_done=True)
    pl.plant.push('trunk', [1e12, 0.0, 0.0], 0.1)            # straight into the plant
    _commands(pl, loads, 0)
    assert pl.unstable and 'unstable' in pl.unstable and pl.finished
    assert pl.done.done() and pl.done.result() == 4
    assert pl.result()['unstable'] == pl.unstable
    assert pl.tick == 0 and pl.pub_state.count == 1          # the reset state never went out
    pl.destroy_node()


def test_tick_sequence_and_stamps():
    """The classification every block uses: next, repeat, late, early, resync; bad stamps."""
    s = TickSequence(gap_ns=10)
    got = [s.check(n) for n in (0, 5, 5, 3, 100)]
    assert got == ['next', 'next', 'repeat', 'late', 'early']
    assert [s.check(n) for n in (1000, 1001, 1002, 1003, 1004)][-1] == 'next'   # resync
    assert s.resyncs == 1 and s.newest == 1004

    class T:
        def __init__(self, sec, nanosec):
            self.sec, self.nanosec = sec, nanosec
    assert valid_stamp_ns(T(1, 5)) == 1_000_000_005
    assert valid_stamp_ns(T(-1, 5)) is None and valid_stamp_ns(T(0, 10 ** 9)) is None


def test_a_failing_callback_is_counted_not_fatal(rclpy_context, synergy_file, spin_until):
    """Through DDS: an exception in a subscription callback is counted; the node goes on."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from biped_control.nodes.common import QOS_CONTROL
    sv = JointServo(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file)), Parameter('joint', value='l_knee')])
    boom = []

    def explode(msg):
        boom.append(msg)
        raise RuntimeError('a bug the checks let through')
    sv.create_subscription(JointState, 'boom', explode, QOS_CONTROL)
    probe = Node('probe', context=rclpy_context)
    pub = probe.create_publisher(JointState, 'boom', QOS_CONTROL)
    ex = SingleThreadedExecutor(context=rclpy_context)
    for n in (sv, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    for _ in range(3):
        pub.publish(JointState())
    assert spin_until(ex, lambda: sv.counters.get('callback_errors') == 3)
    assert 'a bug' in sv.last_rejection and len(boom) == 3
    for n in (sv, probe):
        n.destroy_node()


def test_a_flood_through_dds_is_counted_and_never_answered(rclpy_context, synergy_file,
                                                           spin_until):
    """The real path: 200 corrupt joint_states over DDS into a servo, all counted, no answer."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from biped_control.nodes.common import QOS_CONTROL
    syn = Synergy.load(synergy_file)
    sv = JointServo(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file)), Parameter('joint', value='l_knee')])
    probe = Node('probe', context=rclpy_context)
    pub = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    answers = []
    probe.create_subscription(JointState, 'joint_commands', answers.append, QOS_CONTROL)
    ex = SingleThreadedExecutor(context=rclpy_context)
    for n in (sv, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: pub.get_subscription_count() >= 1)
    bad = _state(syn, 0)
    bad.position = [1e308] * 8
    for batch in range(4):                  # 50 at a time: the QoS keeps the last 100
        for k in range(50):
            pub.publish(_stamp(bad, ns=(50 * batch + k) * PERIOD_NS))
        assert spin_until(ex, lambda: sv.counters.get('rejected_joint_states', 0)
                          == 50 * (batch + 1))
    assert not answers and sv.ticks == 0
    for n in (sv, probe):
        n.destroy_node()
