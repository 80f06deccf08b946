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

"""load_feedforward and joint_servo in a real rclpy graph, against the core computation."""


import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from biped_control.plant.model import COORDS
from biped_control.nodes.common import QOS_CONTROL, QOS_PROGRAM
from biped_control.nodes.function_generator import FunctionGenerator
from biped_control.nodes.joint_servo import JointServo
from biped_control.nodes.load_feedforward import LoadFeedforward
from biped_control.blocks.program import drive_servo_params, LoadProgram
from biped_control.blocks.servo import equivalent_input
from biped_control.synthesis.synergy import Synergy

pytestmark = pytest.mark.ros


def _clock(sec, nsec):
    m = Clock()
    m.clock.sec, m.clock.nanosec = sec, nsec
    return m


def test_feedforward_is_the_servo_inverse_of_the_loads(rclpy_context, synergy_file, spin_until):
    """The published K_j equals equivalent_input(F_L, F_L', phi') of the core at each point."""
    syn = Synergy.load(synergy_file)
    ff = LoadFeedforward(context=rclpy_context, parameter_overrides=[
        Parameter('synergy_file', value=str(synergy_file)), Parameter('use_sim_time', value=True)])
    probe = Node('probe', context=rclpy_context)
    clock = probe.create_publisher(Clock, '/clock', 10)
    got = []
    probe.create_subscription(JointTrajectory, 'feedforward', got.append, QOS_PROGRAM)
    ex = SingleThreadedExecutor(context=rclpy_context)
    for n in (ff, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: (clock.publish(_clock(2, 0)) or True)
                      and any(m.header.stamp.sec == 2 for m in got))
    m = [m for m in got if m.header.stamp.sec == 2][-1]
    assert list(m.joint_names) == list(COORDS)
    t = np.array([2.0 + p.time_from_start.sec + p.time_from_start.nanosec * 1e-9
                  for p in m.points])
    F, dF = LoadProgram(syn).at(t)
    K, _ = equivalent_input(F, dF, np.zeros_like(F), syn.evaluate(t, 1),
                            drive_servo_params(syn))
    np.testing.assert_allclose([p.positions for p in m.points], K, atol=1e-9)
    np.testing.assert_allclose([p.effort for p in m.points], F, atol=1e-9)
    ff.destroy_node()
    probe.destroy_node()


def test_servo_demand_matches_the_core_and_bad_input_is_counted(rclpy_context, synergy_file,
                                                                spin_until):
    """Program + feedforward + joint state in, the valve demand out; NaN is rejected."""
    syn = Synergy.load(synergy_file)
    over = [Parameter('synergy_file', value=str(synergy_file)),
            Parameter('use_sim_time', value=True)]
    fg = FunctionGenerator(context=rclpy_context, parameter_overrides=over + [
        Parameter('joint', value='l_knee')])
    ff = LoadFeedforward(context=rclpy_context, parameter_overrides=over)
    sv = JointServo(context=rclpy_context, parameter_overrides=over + [
        Parameter('joint', value='l_knee')])
    probe = Node('probe', context=rclpy_context)
    clock = probe.create_publisher(Clock, '/clock', 10)
    states = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    cmds = []
    probe.create_subscription(JointState, 'joint_commands', cmds.append, QOS_CONTROL)
    ex = SingleThreadedExecutor(context=rclpy_context)
    for n in (fg, ff, sv, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: (clock.publish(_clock(1, 0)) or True)
                      and sv.program is not None and sv.feedforward is not None
                      and sv.program.covers(1.01) and sv.feedforward.covers(1.01))
    k = COORDS.index('l_knee')
    phi, dphi = 0.5, 0.1
    js = JointState(name=list(COORDS), position=[phi] * 8, velocity=[dphi] * 8)
    js.header.stamp.sec, js.header.stamp.nanosec = 1, 10_000_000
    states.publish(js)
    assert spin_until(ex, lambda: len(cmds) == 1)
    assert cmds[0].name == ['l_knee'] and cmds[0].header.stamp.nanosec == 10_000_000
    bank = drive_servo_params(syn)
    u = syn.evaluate(1.01, 0, k)
    F, dF = LoadProgram(syn).at(1.01)
    K, _ = equivalent_input(F, dF, np.zeros(8), syn.evaluate(1.01, 1), bank)
    expect = bank.kp[k] * (u + K[k] - phi)        # the valve demand: the drive has the rate loop
    assert cmds[0].effort[0] == pytest.approx(expect, rel=1e-6, abs=1e-6)
    dt = sv.p['control_period']
    assert dt == 0.002
    # bad input: NaN and a wrong length are rejected and counted, the node keeps running
    bad = JointState(name=list(COORDS), position=[float('nan')] * 8, velocity=[0.0] * 8)
    bad.header.stamp = js.header.stamp
    short = JointState(name=list(COORDS), position=[0.0] * 3, velocity=[0.0] * 8)
    states.publish(bad)
    states.publish(short)
    assert spin_until(ex, lambda: sv.counters['rejected_messages'] >= 2)
    assert len(cmds) == 1
    js.header.stamp.nanosec = 12_000_000          # the next tick, the state moved on at dphi
    js.position = [phi + dphi * dt] * 8
    states.publish(js)
    assert spin_until(ex, lambda: len(cmds) == 2)
    # the rate sent with a demand (what a real-time plant holds a late one with) is the step
    # to the next tick's demand on that reading
    rate = cmds[0].velocity[0]
    assert abs(rate) > 100.0
    assert cmds[1].effort[0] - cmds[0].effort[0] == pytest.approx(rate * dt, rel=1e-9)
    for n in (fg, ff, sv, probe):
        n.destroy_node()


def test_synced_servo_waits_for_the_dM_of_its_tick(rclpy_context, synergy_file, spin_until):
    """sync_compensation: a tick is answered once the dM stamped with it arrived, with it."""
    over = [Parameter('synergy_file', value=str(synergy_file)),
            Parameter('joint', value='l_knee')]
    fg = FunctionGenerator(context=rclpy_context, parameter_overrides=over)
    ff = LoadFeedforward(context=rclpy_context, parameter_overrides=over[:1])
    sv, ref = (JointServo(context=rclpy_context, parameter_overrides=over + [
        Parameter('sync_compensation', value=sync)]) for sync in (True, False))
    probe = Node('probe', context=rclpy_context)
    states = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    comp = probe.create_publisher(JointState, 'compensation', QOS_CONTROL)
    ex = SingleThreadedExecutor(context=rclpy_context)
    for n in (fg, ff, sv, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: sv.program is not None and sv.feedforward is not None
                      and comp.get_subscription_count() >= 1)
    js = JointState(name=list(COORDS), position=[0.5] * 8, velocity=[0.1] * 8)
    js.header.stamp.nanosec = 10_000_000
    dm = JointState(name=list(COORDS), effort=[7.0] * 8)
    dm.header.stamp.nanosec = 8_000_000                      # the previous tick's dM
    comp.publish(dm)
    states.publish(js)
    assert spin_until(ex, lambda: sv.dMs == (7.0,))
    ex.spin_once(timeout_sec=0.2)
    assert sv.ticks == 0                                     # waits for the dM of 10 ms
    dm.header.stamp.nanosec, dm.effort = 10_000_000, [-3.0] * 8
    comp.publish(dm)
    assert spin_until(ex, lambda: sv.ticks == 1)
    ref.program_stores, ref.feedforward_stores, ref.dMs = (sv.program_stores,
                                                           sv.feedforward_stores, (-3.0,))
    ref.on_state(js)                                        # the same tick with that dM
    assert sv.demand == ref.demand
    # two ticks in flight (the plant's pipeline), their dM in the other order: answered in
    # the order of the ticks, each with its own dM
    cmds = []
    probe.create_subscription(JointState, 'joint_commands', cmds.append, QOS_CONTROL)
    assert spin_until(ex, lambda: comp.get_subscription_count() >= 1
                      and probe.count_publishers('joint_commands') >= 1)
    demands = {}
    for ns in (14_000_000, 16_000_000):
        js.header.stamp.nanosec = ns
        states.publish(js)
        ref.dMs = (float(ns // 1_000_000),)
        ref.on_state(js)
        demands[ns] = ref.demand
    for ns in (16_000_000, 14_000_000):
        dm.header.stamp.nanosec, dm.effort = ns, [float(ns // 1_000_000)] * 8
        comp.publish(dm)
    assert spin_until(ex, lambda: sv.ticks == 3 and len(cmds) >= 4)   # ref's two, then its
    assert [c.header.stamp.nanosec for c in cmds[-2:]] == [14_000_000, 16_000_000]
    assert [c.effort[0] for c in cmds[-2:]] == [demands[14_000_000], demands[16_000_000]]
    for n in (fg, ff, sv, ref, probe):
        n.destroy_node()


def test_a_servo_bank_answers_as_the_servos_of_its_drives(rclpy_context, synergy_file,
                                                          spin_until):
    """A bank of the 8 drives: one command per tick, each demand that of the drive's own servo.

    Per drive, the valve demand of the core (kp (u + K_j - phi) + dM_j), as in the test
    above, for distinct angles, rates and compensating moments; and bad joints are refused.
    """
    syn = Synergy.load(synergy_file)
    over = [Parameter('synergy_file', value=str(synergy_file)),
            Parameter('use_sim_time', value=True)]
    fgs = [FunctionGenerator(context=rclpy_context, parameter_overrides=over + [
        Parameter('joint', value=j)]) for j in COORDS]
    ff = LoadFeedforward(context=rclpy_context, parameter_overrides=over)
    sv = JointServo(context=rclpy_context, parameter_overrides=over + [
        Parameter('joints', value=','.join(COORDS))])
    probe = Node('probe', context=rclpy_context)
    clock = probe.create_publisher(Clock, '/clock', 10)
    states = probe.create_publisher(JointState, 'joint_states', QOS_CONTROL)
    comp = probe.create_publisher(JointState, 'compensation', QOS_CONTROL)
    cmds = []
    probe.create_subscription(JointState, 'joint_commands', cmds.append, QOS_CONTROL)
    ex = SingleThreadedExecutor(context=rclpy_context)
    for n in (*fgs, ff, sv, probe):
        ex.add_node(n)

    def ready():
        clock.publish(_clock(1, 0))
        return all(sv.program_stores[j].covering(1.01) is not None
                   and sv.feedforward_stores[j].covering(1.01) is not None for j in COORDS) \
            and comp.get_subscription_count() >= 1
    assert spin_until(ex, ready)
    dM = [float(k) - 3.5 for k in range(8)]
    dm = JointState(name=list(COORDS), effort=dM)
    comp.publish(dm)
    assert spin_until(ex, lambda: sv.dMs == tuple(dM))
    bank = drive_servo_params(syn)
    F, dF = LoadProgram(syn).at(1.01)
    K, _ = equivalent_input(F, dF, np.zeros(8), syn.evaluate(1.01, 1), bank)
    u = syn.evaluate(1.01, 0)
    err = np.array([1e-4 * (k - 3.5) for k in range(8)])   # distinct, below saturation
    phi = u + K - err
    js = JointState(name=list(COORDS), position=list(phi), velocity=[0.05 * k for k in range(8)])
    js.header.stamp.sec, js.header.stamp.nanosec = 1, 10_000_000
    states.publish(js)
    assert spin_until(ex, lambda: len(cmds) == 1)
    assert list(cmds[0].name) == list(COORDS) and cmds[0].header.stamp.nanosec == 10_000_000
    expect = bank.kp * err + np.asarray(dM)
    assert np.all(np.abs(expect) < 2000.0)
    np.testing.assert_allclose(cmds[0].effort, expect, rtol=1e-6, atol=1e-3)
    for n in (*fgs, ff, sv, probe):
        n.destroy_node()
    for bad in ('l_knee,l_knee', 'l_knee,elbow'):
        with pytest.raises(ValueError, match='joints'):
            JointServo(context=rclpy_context, parameter_overrides=over + [
                Parameter('joints', value=bad)])
    with pytest.raises(ValueError, match='not both'):
        JointServo(context=rclpy_context, parameter_overrides=over + [
            Parameter('joints', value='l_knee'), Parameter('joint', value='l_knee')])
