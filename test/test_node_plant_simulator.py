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

"""plant_simulator in a real rclpy graph: lock-step ticks, bad input, determinism, exit codes."""

import math
import os
import subprocess
import sys
import time

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from biped_control.blocks.program import drive_servo_params
from biped_control.plant.model import COORDS
from biped_control.nodes.common import QOS_CONTROL
from biped_control.nodes.plant_simulator import PlantSimulator
from biped_control.synthesis.synergy import Synergy

pytestmark = pytest.mark.ros

PERIOD_NS = 2_000_000


def _ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class FakeServos(Node):
    """Answer every joint_states with the 8 drives' commands stamped with its tick."""

    def __init__(self, context, torques):
        """Subscribe to the plant's outputs; ``torques(tick_ns)`` gives the 8 torques."""
        super().__init__('fake_servos', context=context)
        self.torques = torques
        self.answer = len(COORDS)          # how many of the 8 drives answer
        self.states, self.clocks, self.forces = [], [], []
        self.cmd = self.create_publisher(JointState, 'joint_commands', QOS_CONTROL)
        self.push = self.create_publisher(WrenchStamped, 'push', QOS_CONTROL)
        self.create_subscription(JointState, 'joint_states', self.on_state, QOS_CONTROL)
        self.create_subscription(Clock, '/clock', self.clocks.append, QOS_CONTROL)
        self.create_subscription(JointState, 'foot_forces', self.forces.append,
                                 QOS_CONTROL)

    def command(self, drive, torque, stamp):
        """Publish one servo's command."""
        m = JointState(name=[drive], effort=[float(torque)])
        m.header.stamp = stamp
        self.cmd.publish(m)

    def on_state(self, msg):
        """Play the servos: one command per drive, stamped with the tick."""
        self.states.append(msg)
        tq = self.torques(_ns(msg.header.stamp))
        for k in range(self.answer):
            self.command(COORDS[k], tq[k], msg.header.stamp)


def _graph(ctx, synergy_file, torques, **params):
    over = [Parameter('synergy_file', value=str(synergy_file))]
    over += [Parameter(k, value=v) for k, v in params.items()]
    plant = PlantSimulator(context=ctx, parameter_overrides=over)
    probe = FakeServos(ctx, torques)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(plant)
    ex.add_node(probe)
    return plant, probe, ex


def test_lockstep_advances_tick_by_tick(rclpy_context, synergy_file, spin_until):
    """Stamps step by control_period, /clock equals them, weight on the feet, 7 of 8 waits."""
    syn = Synergy.load(synergy_file)
    loads = np.asarray(syn.loads[0], dtype=float)
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: loads)
    assert spin_until(ex, lambda: len(probe.states) >= 1)
    t0 = time.monotonic()
    n = 300
    assert spin_until(ex, lambda: len(probe.states) >= n + 1)
    rate = n / (time.monotonic() - t0)
    print(f'lockstep: {rate:.0f} ticks/s')
    stamps = sorted({_ns(m.header.stamp) for m in probe.states})
    assert stamps[0] == 0
    assert np.all(np.diff(stamps) == PERIOD_NS)
    assert list(probe.states[0].name) == list(COORDS)
    # the drives start at the nominal loads; with the valve demand held at those loads, each
    # drive's tachometer loop pulls its torque by -kd dq, through the pressure lag (tau_a
    # 30 ms) over the tick's two physics steps: the mean rate of the tick, to first order
    # (within 10 %: the stance ankle's rate changes most within the tick, 9 % off the mean)
    np.testing.assert_allclose(probe.states[0].effort, loads)
    bank = drive_servo_params(syn)
    dq = 0.5 * (np.array(probe.states[0].velocity) + np.array(probe.states[1].velocity))
    lag = 1.0 - np.exp(-PERIOD_NS / 1e9 / bank.tau_a)
    np.testing.assert_allclose(probe.states[1].effort, loads - lag * bank.kd * dq,
                               rtol=0.1, atol=3.0)   # the rates change within the tick
    last = stamps[-1]
    assert spin_until(ex, lambda: any(_ns(c.clock) == last for c in probe.clocks))
    clocks = {_ns(c.clock) for c in probe.clocks}
    assert clocks <= set(stamps) | {last + PERIOD_NS} and len(clocks) >= 0.9 * len(stamps)
    f0 = probe.forces[0]
    assert list(f0.name) == ['l_A', 'l_B', 'l_C', 'r_A', 'r_B', 'r_C'] and len(f0.effort) == 6
    assert _ns(f0.header.stamp) == 0                        # stamped with its tick
    # at phase 0 the synergy's body accelerates upwards: the feet carry not the weight m g
    # (687 N) but the vertical ground reaction of its inverse dynamics (847 N for 'level')
    fz = float(plant.reset_info['ground_force'][2])
    assert fz > 0.5 * plant.bm.total_mass * 9.81
    assert sum(f0.effort) == pytest.approx(fz, rel=0.2)
    # only 7 of the 8 servos answer: the plant waits
    probe.answer = 7
    seen = len(probe.states)
    assert spin_until(ex, lambda: len(probe.states) > seen)
    tick = plant.tick
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)
    assert plant.tick == tick
    # after 0.2 s without the eighth command the plant re-publishes the same tick (a late
    # joiner's chance), never the next one
    again = probe.states[seen:]
    assert len(again) >= 2 and {_ns(m.header.stamp) for m in again} == {tick * PERIOD_NS}
    assert plant.counters['stalls'] >= 1
    # the eighth arrives: the plant steps
    probe.answer = 8
    last = probe.states[-1].header.stamp
    probe.command(COORDS[7], loads[7], last)
    assert spin_until(ex, lambda: plant.tick == tick + 1)
    assert spin_until(ex, lambda: _ns(probe.states[-1].header.stamp) == _ns(last) + PERIOD_NS)
    plant.destroy_node()
    probe.destroy_node()


def test_bad_input_is_rejected_and_counted(rclpy_context, synergy_file, spin_until):
    """NaN, an unknown drive, a length mismatch, an unknown body: counted; stale: counted."""
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: np.zeros(8))
    probe.answer = 0
    assert spin_until(ex, lambda: len(probe.states) >= 1)
    stamp = probe.states[0].header.stamp
    m = JointState(name=['l_knee'], effort=[float('nan')])
    m.header.stamp = stamp
    probe.cmd.publish(m)
    m = JointState(name=['l_elbow'], effort=[1.0])
    m.header.stamp = stamp
    probe.cmd.publish(m)
    m = JointState(name=['l_knee', 'r_knee'], effort=[1.0])
    m.header.stamp = stamp
    probe.cmd.publish(m)
    w = WrenchStamped()
    w.header.frame_id = 'tail'
    w.wrench.force.x = 10.0
    probe.push.publish(w)
    m = JointState(name=['l_knee'], effort=[1.0])
    m.header.stamp.sec = 7                       # not the tick the plant waits for
    probe.cmd.publish(m)
    assert spin_until(ex, lambda: plant.counters['rejected_messages'] >= 4
                      and plant.counters['stale_commands'] >= 1)
    assert plant.counters['rejected_messages'] == 4 and plant.tick == 0
    # the node keeps running: a good push and a full command set advance it
    w.header.frame_id = 'trunk'
    probe.push.publish(w)
    assert spin_until(ex, lambda: plant.counters['pushes'] == 1)
    probe.answer = 8
    for k, d in enumerate(COORDS):
        probe.command(d, 0.0, stamp)
    assert spin_until(ex, lambda: plant.tick >= 3)
    plant.destroy_node()
    probe.destroy_node()


def test_a_push_stamped_ahead_waits_for_its_tick(rclpy_context, synergy_file, spin_until):
    """A push stamped t = 20 ms, sent at t = 0, is applied at the tick of 20 ms, not before."""
    syn = Synergy.load(synergy_file)
    loads = np.asarray(syn.loads[0], dtype=float)
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: loads)
    probe.answer = 0                             # hold the plant at tick 0 while the push goes
    assert spin_until(ex, lambda: probe.push.get_subscription_count() >= 1
                      and len(probe.states) >= 1)
    w = WrenchStamped()
    w.header.frame_id = 'trunk'
    w.header.stamp.nanosec = 20_000_000
    w.wrench.force.x = 40.0
    probe.push.publish(w)
    assert spin_until(ex, lambda: len(plant.pushes_due) == 1)
    assert plant.counters['pushes'] == 0 and plant.tick == 0
    probe.answer = 8
    probe.on_state(probe.states[-1])             # answer tick 0: the lock-step resumes
    assert spin_until(ex, lambda: plant.tick >= 15)
    assert plant.counters['pushes'] == 1 and not plant.pushes_due
    assert plant.push_log == [(0.02, 'trunk', [40.0, 0.0, 0.0])]
    plant.destroy_node()
    probe.destroy_node()


def _run(ctx, synergy_file, spin_until, n, **params):
    syn = Synergy.load(synergy_file)
    loads = np.asarray(syn.loads[0], dtype=float)

    def torques(ns):
        k = ns // PERIOD_NS
        return loads + 2.0 * np.sin(0.1 * k + np.arange(8))
    plant, probe, ex = _graph(ctx, synergy_file, torques, **params)
    assert spin_until(ex, lambda: len({_ns(m.header.stamp) for m in probe.states}) >= n)
    by_stamp = {}
    for m in probe.states:
        by_stamp.setdefault(_ns(m.header.stamp), (list(m.position), list(m.velocity),
                                                  list(m.effort)))
    plant.destroy_node()
    probe.destroy_node()
    return [by_stamp[k * PERIOD_NS] for k in range(n)]


def test_same_commands_give_the_same_states(rclpy_context, synergy_file, spin_until):
    """Two runs of N ticks with the same command sequence give identical joint_states."""
    a = _run(rclpy_context, synergy_file, spin_until, 100)
    b = _run(rclpy_context, synergy_file, spin_until, 100)
    assert a == b
    assert a[0][0] != a[-1][0]                  # it did move


def test_the_pipeline_publishes_a_tick_ahead_and_runs_as_without(rclpy_context, synergy_file,
                                                                 spin_until):
    """pipeline: tick k+1 goes out at tick k, before tick k's commands; the same run.

    With sensor_delay = control_period the readings of tick k+1 are the state of tick k, so
    the plant publishes ticks 0 and 1 before any command, and tick k+1 as soon as it has
    stepped to tick k.  Fed the same commands, its joint states (positions and rates) are
    those of the plant without pipeline at the same delay, tick for tick; the effort (the
    drives' torques at the newest step) is one tick older.  Without delay it is refused.
    """
    a = _run(rclpy_context, synergy_file, spin_until, 60, sensor_delay=0.002)
    b = _run(rclpy_context, synergy_file, spin_until, 60, sensor_delay=0.002, pipeline=True)
    assert [x[:2] for x in a] == [x[:2] for x in b]
    assert [x[2] for x in a[:-1]] == [x[2] for x in b[1:]]
    assert a[5][0] != a[50][0]                  # it did move
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: np.zeros(8),
                              sensor_delay=0.002, pipeline=True)
    probe.answer = 0                            # nobody answers: two ticks in flight
    assert spin_until(ex, lambda: {0, PERIOD_NS} <= {_ns(m.header.stamp)
                                                     for m in probe.states})
    assert plant.tick == 0
    plant.destroy_node()
    probe.destroy_node()
    with pytest.raises(ValueError, match='pipeline needs sensor_delay'):
        PlantSimulator(context=rclpy_context, parameter_overrides=[
            Parameter('synergy_file', value=str(synergy_file)),
            Parameter('pipeline', value=True), Parameter('sensor_delay', value=0.001)])


def _commands(stamp_ns, efforts, rates=None):
    m = JointState(name=list(COORDS), effort=[float(v) for v in efforts])
    if rates is not None:
        m.velocity = [float(v) for v in rates]
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return m


@pytest.mark.parametrize('hold', ['first_order', 'zero_order'])
def test_realtime_holds_a_late_demand(rclpy_context, synergy_file, hold):
    """Realtime: a tick stepped before its command holds the newest one (command_hold).

    first_order: the demand plus its rate (the servo's joint_commands velocity) times its
    age, up to 0.02 s; zero_order: the demand as it was.  A command for a tick not stepped
    yet waits for it.  Rates of the wrong length or not finite are rejected.
    """
    P = 4_000_000
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: np.zeros(8),
                              mode='realtime', control_period=0.004, duration=1.0,
                              command_hold=hold)
    v, r = np.linspace(-50.0, 50.0, 8), np.linspace(100.0, -100.0, 8)
    plant.on_command(_commands(0, v, r))
    plant.tick = 2                              # tick 0's command is two ticks old
    first = hold == 'first_order'
    np.testing.assert_allclose(plant._held(), v + r * 0.008 if first else v, rtol=1e-12)
    plant.tick = 10                             # 40 ms old: extrapolated for 20 ms only
    np.testing.assert_allclose(plant._held(), v + r * 0.02 if first else v, rtol=1e-12)
    plant.on_command(_commands(11 * P, v + 1.0, r))    # ahead of the tick: parked
    plant._due_commands()
    assert list(plant.newest_ns) == [0] * 8
    plant.tick = 11
    plant._due_commands()                       # now due: the newest, on time
    assert list(plant.newest_ns) == [11 * P] * 8
    np.testing.assert_array_equal(plant._held(), v + 1.0)
    n = plant.counters['rejected_messages']
    plant.on_command(_commands(12 * P, v, r[:3]))
    plant.on_command(_commands(12 * P, v, [math.nan] + list(r[1:])))
    assert plant.counters['rejected_messages'] == n + 2
    assert list(plant.newest_ns) == [11 * P] * 8
    plant.destroy_node()
    probe.destroy_node()


def test_realtime_steps_on_its_own_until_duration(rclpy_context, synergy_file, spin_until):
    """Realtime started at once (realtime_start: matched) steps without commands, zero demand.

    And it stops at duration.
    """
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: np.zeros(8),
                              mode='realtime', duration=0.02, realtime_start='matched')
    probe.answer = 0
    assert spin_until(ex, lambda: plant.finished)
    assert plant.tick == 10
    # every tick is published, but those stepped in a catch-up after a late timer (overrun)
    assert spin_until(ex, lambda: len(probe.states) + plant.counters['overrun_ticks'] >= 11)
    # the drives ran on zero valve demands (their torques: the tachometer loops' alone)
    assert list(plant.newest) == [0.0] * 8
    assert list(probe.states[-1].effort) == list(plant.plant.torques)
    plant.destroy_node()
    probe.destroy_node()


def test_realtime_holds_tick_0_until_every_drive_answered(rclpy_context, synergy_file,
                                                          spin_until):
    """The default realtime start: tick 0 is held, re-published, until all 8 drives answer.

    With 7 servos answering the plant stays at tick 0 for 0.5 s of wall time and publishes
    tick 0 again (the hold's 0.2 s timer); once the 8th answers, the wall clock starts and
    the plant steps to its duration.
    """
    import time
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: np.zeros(8),
                              mode='realtime', duration=0.02)
    probe.answer = 7
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.02)
    assert plant.tick == 0 and not plant.started and plant._rt_t0 is None
    assert len(probe.states) >= 2 and {_ns(m.header.stamp) for m in probe.states} == {0}
    probe.answer = 8
    probe.on_state(probe.states[-1])             # the 8th drive answers tick 0
    assert spin_until(ex, lambda: plant.finished)
    assert plant.started and plant.tick == 10
    plant.destroy_node()
    probe.destroy_node()


def test_realtime_steps_the_ticks_due_by_the_wall_clock(rclpy_context, synergy_file):
    """The world does not wait: a timer 3 ticks late steps 3 ticks, publishes the newest.

    Deterministic: the wall-clock origin of tick 0 is set 3 control periods (of 20 ms) in
    the past and the timer callback called once by hand.
    """
    import time
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: np.zeros(8),
                              mode='realtime', control_period=0.02, duration=1.0)
    plant._rt_t0 = time.perf_counter() - 3 * 0.02
    plant._on_realtime()
    assert plant.tick == 3 and plant.counters['overrun_ticks'] == 2
    # called again at once: nothing is due (tick 3 is due now; the origin is set again, so
    # the first call's own run time, beyond half a tick on a loaded machine, does not count)
    plant._rt_t0 = time.perf_counter() - 3 * 0.02
    plant._on_realtime()
    assert plant.tick == 3 and plant.counters['overrun_ticks'] == 2
    assert plant.result()['overrun_ticks'] == 2
    plant.destroy_node()
    probe.destroy_node()


def test_a_catch_up_that_reaches_the_duration_publishes_its_newest_tick(
        rclpy_context, synergy_file, spin_until):
    """A timer late past the end steps the ticks left, counts them, publishes the last one.

    Deterministic, as above: 5 ticks are due, the run has 3 (60 ms of 20 ms ticks).
    """
    import time
    plant, probe, ex = _graph(rclpy_context, synergy_file, lambda ns: np.zeros(8),
                              mode='realtime', control_period=0.02, duration=0.06)
    plant._rt_t0 = time.perf_counter() - 5 * 0.02
    plant._on_realtime()
    assert plant.finished and plant.tick == 3 and plant.counters['overrun_ticks'] == 2
    assert spin_until(ex, lambda: 3 * 20_000_000 in {
        _ns(m.header.stamp) for m in probe.states})
    plant.destroy_node()
    probe.destroy_node()


def test_executable_help_and_bad_parameter(synergy_file):
    """--help exits 0; a control_period that is no multiple of the timestep exits 2."""
    cmd = [sys.executable, '-m', 'biped_control.nodes.plant_simulator']
    r = subprocess.run(cmd + ['--help'], capture_output=True, text=True, timeout=60,
                       env=dict(os.environ))
    assert r.returncode == 0 and 'control_period' in r.stdout and 'lockstep' in r.stdout
    r = subprocess.run(cmd + ['--ros-args', '-p', f'synergy_file:={synergy_file}',
                              '-p', 'control_period:=0.0015'],
                       capture_output=True, text=True, timeout=60, env=dict(os.environ))
    assert r.returncode == 2, r.stderr
    assert 'integer multiple of the model timestep' in r.stderr and 'Traceback' not in r.stderr
