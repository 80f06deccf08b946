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

"""plant_simulator: the MuJoCo biped of Fig. 18 (biped_control.plant.simulation.Plant) as a node.

The plant starts in the synergy's pose at phase 0 (Plant.reset_from_synergy) and advances
``control_period / timestep`` physics steps per control tick, holding the servos' valve
demands over the tick.  It simulates the eight pneumatic drives too (Plant with ``drives``):
each closes its tachometer loop on its own rate at every physics step, lags and saturates
(biped_control.blocks.servo.PneumaticServo.drive), with the servo parameters (bandwidth_hz,
frontal_bandwidth_hz, zeta, tau_a, tau_max), which must be the servos' (launch_graph passes
the same).  It is the source of the sim time: tick k is at t_k = k * control_period, published
on ``/clock`` (when ``publish_clock``) and as the stamp of every message of the tick.

Modes
    lockstep (default): after publishing tick k the plant waits until, for every one of the 8
    drives (model.COORDS), a command stamped t_k has arrived on ``joint_commands``; then it
    steps once and publishes tick k+1.  Commands with another stamp are stale (ignored and
    counted).  Whenever a tick waits for more than 0.2 s of wall time (before the first full
    set, or when a node joined late) the tick and /clock are re-published, so that
    late-joining nodes catch up (counted as ``stalls`` after tick 0).  The same command
    sequence gives the same states (MuJoCo's step is deterministic; nothing depends on wall
    time).
    realtime: a wall-clock timer at ``control_period`` steps the plant with the newest command
    of each drive, without waiting; a drive whose command of the tick has not arrived holds
    the newest to first order, with the rate its servo sent (``command_hold``;
    blocks.servo.held_demand).  It starts when every drive has answered tick 0
    (``realtime_start: commands``, the default; tick 0 is re-published every 0.2 s until
    then), as a machine's servos are on before it is released from its stand; with
    ``realtime_start: matched`` at once, a drive commanding zero torque until its first
    command.  The plant is the world:
    its time follows the wall clock from tick 0 on, so when a timer callback comes late (the
    executor was busy) it steps every tick that was due, on the commands it has, and
    publishes the state of the newest (the ticks stepped without being published are counted
    as ``overrun_ticks``).
    pipeline (with ``sensor_delay`` >= ``control_period``): the readings the servos see for
    tick k+1 are those of ``sensor_delay`` before t_{k+1}, which the plant already has at
    tick k; so it publishes tick k+1 as soon as it has stepped to tick k, before it waits
    for (lock-step) or steps with (realtime) the commands of tick k.  The graph computes tick
    k+1 while the plant waits for and steps tick k, as a sampled-data controller computes
    during the sample period the command it applies at the next sampling instant.  In
    lock-step the commands, and so the run, are those without ``pipeline`` at the same
    ``sensor_delay`` (the nodes answer two ticks in flight in their order:
    nodes.common.TickJoin); in realtime a command is on time when it arrives within two
    control periods of the reading it answers, instead of one; commands for a tick not yet
    stepped wait for it.

Per tick it publishes, in this order: ``/clock`` (rosgraph_msgs/Clock, every
``clock_every`` ticks), ``imu`` (sensor_msgs/Imu, frame ``imu``: trunk orientation, gyro,
accelerometer), ``base_pose`` (geometry_msgs/PoseStamped, frame ``world``: the pelvis),
``foot_forces`` (sensor_msgs/JointState as a stamped, named vector: name = [l_A, l_B, l_C,
r_A, r_B, r_C], effort = the six transducer forces in N of Fig. 9, the touch sensors; on level
ground the normal force is the vertical one) — these three only while somebody subscribes
them — and last ``joint_states``
(sensor_msgs/JointState: the 8 internal coordinates, their rates, and as effort the torques
of the drives at the end of the previous tick), all with QOS_CONTROL.

Subscribes ``joint_commands`` (sensor_msgs/JointState: name = the drives, effort = the valve
demands ``kp (u - phi) + dM`` of the servos, N m,
stamp = the tick answered) and ``push`` (geometry_msgs/WrenchStamped: wrench.force [N, world]
applied at the CoM of the body named in header.frame_id for ``push_duration``, from the first
tick at or after header.stamp: a push stamped ahead is held until its time, so a scenario is
deterministic whenever it was sent; a zero stamp means now).  Bad messages
(unknown names, NaN or inf, mismatched lengths, unknown bodies) are rejected and counted.
When the biped falls (Plant.fallen) it warns once and keeps stepping.  When the simulation
becomes unstable (Plant.instability: MuJoCo found NaN, inf or huge values and reset its
state) it stops stepping, reports it (diagnostics ERROR, ``unstable`` in the result) and, with
``exit_when_done``, ends with exit status 4.  With ``command_publishers`` set (launch_graph sets
it to the 8 servos), a further publisher on ``joint_commands`` (a second servo for a drive, a
stray tool) would decide some ticks' torques, since the first command of a tick counts: the
plant then stops stepping, names the publishers (diagnostics ERROR, ``interference`` in the
result) and, with ``exit_when_done``, ends with exit status 5.  Demands beyond
``limits.max_torque`` and pushes beyond ``limits.max_push_force`` (config/biped.yaml) are
rejected and counted.

Run: ``ros2 run biped_control plant_simulator --ros-args
-p synergy_file:=out/synergy/level_flat/synergy.npz``.
"""

from __future__ import annotations

from array import array
from collections import deque
import json
from pathlib import Path
import time

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
import mujoco
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.task import Future
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import Imu, JointState

from ..blocks.servo import COMMAND_HOLDS, held_demand
from ..plant.model import BipedModel, COORDS
from ..plant.simulation import Plant, TRANSDUCER_ORDER
from ..params import load_limits
from .common import (BipedNode, bounded, load_synergy, ParameterSpec, QOS_CONTROL, run_node,
                     stamp_msg, STORE_HORIZON_NS, valid_stamp_ns, VALUE_LIMIT)
from .programs import SERVO_PARAMS, servo_bank

PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz: the plant starts in its pose at phase 0',
                  read_only=True),
    ParameterSpec('control_period', 0.002, 'control tick (s), an integer multiple of the '
                  'model timestep', lo=1e-4, hi=0.1, read_only=True),
    ParameterSpec('mode', 'lockstep', 'lockstep: step when all 8 commands of the tick are in; '
                  'realtime: step on a wall-clock timer', read_only=True,
                  choices=('lockstep', 'realtime')),
    ParameterSpec('realtime_start', 'commands', 'realtime: commands: hold tick 0 (re-published '
                  'every 0.2 s) until every drive has answered it, then start the wall clock '
                  '(the servos are on before the biped is released); matched: start once the '
                  'start_* subscribers and publishers have matched', read_only=True,
                  choices=('commands', 'matched')),
    ParameterSpec('duration', 0.0, 'sim time (s) after which the plant stops stepping; '
                  '0 = forever', lo=0.0, hi=1e9),
    ParameterSpec('push_duration', 0.1, 'how long (s) a push on topic push lasts',
                  lo=0.0, hi=100.0),
    ParameterSpec('exit_when_done', False, 'end the process when the duration is reached '
                  '(exit status 0 upright, 3 fallen; the launcher\'s processes mode)'),
    ParameterSpec('result_file', '', 'when the duration is reached, write ticks, sim and '
                  'wall time, fallen and the tick latency to this JSON file',
                  read_only=True),
    ParameterSpec('start_clock_subscribers', 0, 'publish the first tick only once /clock has '
                  'this many subscribers (the program publishers)', lo=0, hi=1000,
                  read_only=True),
    ParameterSpec('start_state_subscribers', 0, 'publish the first tick only once '
                  'joint_states has this many subscribers (the servos, ...)', lo=0, hi=1000,
                  read_only=True),
    ParameterSpec('start_push_publishers', 0, 'publish the first tick only once push has this '
                  'many publishers (a scenario that will send one)', lo=0, hi=1000,
                  read_only=True),
    ParameterSpec('mass_scale', 1.0, 'every mass and inertia of the simulated biped times '
                  'this (a model error: the synergy and K_j keep the model\'s)', lo=0.5, hi=2.0,
                  read_only=True),
    ParameterSpec('sensor_delay', 0.0, 'seconds (a multiple of the model timestep) by which '
                  'joint_states, foot_forces and imu lag the plant: what the servos and the '
                  'feedback blocks see is that old (deterministic in lock-step)',
                  lo=0.0, hi=0.1, read_only=True),
    ParameterSpec('command_hold', 'first_order', 'realtime: a tick stepped before its command '
                  'arrived holds the newest demand to first order, with the rate the servo '
                  'sent (joint_commands velocity), for up to 0.02 s (first_order), or at its '
                  'value (zero_order)', read_only=True, choices=COMMAND_HOLDS),
    ParameterSpec('pipeline', False, 'publish the readings of tick k+1 as soon as the plant '
                  'has stepped to tick k (they are sensor_delay old, which must be at least '
                  'control_period), so that the graph computes tick k+1 while the plant waits '
                  'for and steps tick k: the same commands as without in lock-step; in '
                  'realtime the graph has two control periods to answer instead of one',
                  read_only=True),
    ParameterSpec('command_publishers', 0, 'the publishers joint_commands must have (one per '
                  'servo); more stop the run, named (0: not checked)', lo=0, hi=1000,
                  read_only=True),
    ParameterSpec('publish_clock', True, 'publish the sim time on /clock'),
    ParameterSpec('clock_every', 1, 'publish /clock every this many ticks (each node on sim '
                  'time pays one callback per /clock message)', lo=1, hi=1000),
) + SERVO_PARAMS

#: Exit status of a run the simulation of which became unstable (run_node: the done future).
UNSTABLE_STATUS = 4
#: Exit status of a run stopped because joint_commands had more publishers than servos.
INTERFERENCE_STATUS = 5
#: Pushes held for a later stamp, at most.
MAX_PENDING_PUSHES = 100

#: Realtime: commands held for a tick not stepped yet (pipeline: the next tick's), at most.
MAX_AHEAD = 4 * len(COORDS)

#: Wall time (s) between re-publications of tick 0 while lockstep waits for its first commands.
KICK_PERIOD = 0.2


class PlantSimulator(BipedNode):
    """Simulate the biped; publish its sensors per tick; take torques and pushes."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the plant in the synergy's pose, start the timers."""
        super().__init__('plant_simulator', PARAMS, **kwargs)
        self.bm = BipedModel()
        self.limits = load_limits()
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        self.synergy = load_synergy(self.p['synergy_file'])
        self.synergy.check_biped(self.bm.params, "the plant's model")
        self.plant = Plant(self.bm, drives=servo_bank(self, self.synergy),
                           mass_scale=self.p['mass_scale'])
        ts = self.plant.timestep
        period = self.p['control_period']
        ratio = period / ts
        self.n_sub = int(round(ratio))
        if self.n_sub < 1 or abs(ratio - self.n_sub) > 1e-6:
            raise ValueError(f'parameter control_period = {period} s must be an integer '
                             f'multiple of the model timestep {ts} s')
        self.period_ns = int(round(period * 1e9))
        d_ratio = self.p['sensor_delay'] / ts
        self.n_delay = int(round(d_ratio))
        if abs(d_ratio - self.n_delay) > 1e-6:
            raise ValueError(f"parameter sensor_delay = {self.p['sensor_delay']} s must be an "
                             f'integer multiple of the model timestep {ts} s')
        self.lead = 1 if self.p['pipeline'] else 0   # ticks published ahead of the world
        if self.n_delay < self.lead * self.n_sub:
            raise ValueError(f"parameter pipeline needs sensor_delay >= control_period "
                             f"({period:g} s), got {self.p['sensor_delay']:g} s: the readings "
                             'of tick k+1 must exist at tick k')
        self.reset_info = info = self.plant.reset_from_synergy(self.synergy, t=0.0)
        self.index = {n: k for k, n in enumerate(COORDS)}
        self.tick = 0
        self.applied = np.asarray(info['loads'], dtype=float).copy()   # effort of tick 0
        self.pending: dict[str, float] = {}        # lockstep: commands of the current tick
        self.pending_next: dict[str, float] = {}   # lockstep, pipeline: of the next tick
        self.ahead = []          # realtime: (stamp ns, drive, torque, rate), a tick not yet due
        self.newest = np.zeros(len(COORDS))         # realtime: newest torque per drive
        self.newest_rate = np.zeros(len(COORDS))    # realtime: its rate (N m/s)
        self.latencies = []     # s, per tick: joint_states published -> the 8th command in
        self.newest_ns = np.full(len(COORDS), -1, dtype=np.int64)
        self.started = False                        # a full command set has arrived
        self.finished = False
        self.fell = False
        self.fall_time = None           # s: the sim time of the first fallen tick
        self.unstable = None                        # why the simulation became unstable
        self.interference = None                    # who else publishes joint_commands
        self.answered: dict[str, float] = {}        # lockstep: the commands of the last step
        self.counters.update(stale_commands=0, pushes=0, stalls=0, duplicate_commands=0,
                             conflicting_commands=0, dropped_pushes=0, early_commands=0,
                             overrun_ticks=0, late_command_ticks=0)
        self._rt_t0 = None         # realtime: perf_counter of tick 0 (the world's time origin)
        self._kick_tick = -1
        self._first_done = False
        self.pushes_due = []       # (stamp ns, body, force): pushes stamped ahead of the clock
        self.push_log = []         # (sim time applied, body, force) of every push applied
        self.done = Future()       # completed when the duration is reached
        self._wall_start = self._wall_end = None   # perf_counter at the first step, at the end
        # sensor readings of the last n_delay physics steps (oldest first), when delayed
        self.past: deque = deque(maxlen=self.n_delay + 1)
        if self.n_delay:
            self.past.append(self._reading())
        self._messages()
        self.pub_clock = self.create_publisher(ClockMsg, '/clock', QOS_CONTROL)
        self.pub_forces = self.create_publisher(JointState, 'foot_forces', QOS_CONTROL)
        self.pub_imu = self.create_publisher(Imu, 'imu', QOS_CONTROL)
        self.pub_pose = self.create_publisher(PoseStamped, 'base_pose', QOS_CONTROL)
        self.pub_state = self.create_publisher(JointState, 'joint_states', QOS_CONTROL)
        self.sub_cmd = self.create_subscription(JointState, 'joint_commands', self.on_command,
                                                QOS_CONTROL)
        self.sub_push = self.create_subscription(WrenchStamped, 'push', self.on_push,
                                                 QOS_CONTROL)
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._first = self.create_timer(0.01, self._on_first, clock=wall)
        if self.p['mode'] == 'lockstep':
            self._kick = self.create_timer(KICK_PERIOD, self._on_kick, clock=wall)
        else:
            self._kick = None
            self._rt = self.create_timer(period, self._on_realtime, clock=wall, autostart=False)
            self._hold = self.create_timer(KICK_PERIOD, self._on_hold, clock=wall,
                                           autostart=False)
        self.create_timer(1.0, self._diagnostics, clock=wall)
        self.get_logger().info(
            f"{self.p['mode']}: {self.synergy.meta['gait']} S = {self.synergy.meta['S']:g}, "
            f'T = {self.synergy.period:g} s, tick {period:g} s = {self.n_sub} x {ts:g} s')

    # ------------------------------------------------------------------ time
    @property
    def sim_time(self) -> float:
        """Return the sim time [s] of the current tick."""
        return self.tick * self.period_ns / 1e9

    def _stamp(self):
        return stamp_msg(self.tick * self.period_ns)

    # ------------------------------------------------------------------ output
    def _reading(self) -> tuple:
        """Return the sensors now: (joint angles, rates, pad forces, gyro, accel, quat)."""
        pl = self.plant
        q, dq = pl.joint_state()
        gyro, acc, quat = pl.imu()
        return q, dq, pl.transducer_forces(), gyro, acc, quat

    def _messages(self) -> None:
        """Build the per-tick messages once; publish_tick refills them (no per-tick allocs)."""
        self._m_clock = ClockMsg()
        self._m_forces = JointState(name=list(TRANSDUCER_ORDER))
        self._m_imu = Imu()
        self._m_imu.header.frame_id = 'imu'
        self._m_pose = PoseStamped()
        self._m_pose.header.frame_id = 'world'
        self._m_state = JointState(name=list(COORDS))

    def publish_tick(self, force_clock: bool = False, in_flight: bool = False) -> None:
        """Publish the newest tick: /clock, imu, base_pose, foot_forces, joint_states.

        The newest tick is the world's (``tick``), or the next one with ``pipeline``.  With
        ``in_flight`` every tick whose commands are still to come goes out again (the world's
        and, with ``pipeline``, the next), oldest first: the start, and a tick re-published
        for late joiners.
        """
        first = self.tick if in_flight else self.tick + self.lead
        for k in range(first, self.tick + self.lead + 1):
            self._publish_sensors(k, force_clock)

    def _delayed(self, k: int):
        """Return the reading published for tick ``k`` (sensor_delay before t_k), or None."""
        if not self.n_delay:
            return None
        back = self.n_delay - (k - self.tick) * self.n_sub    # physics steps before now
        return self.past[max(0, len(self.past) - 1 - back)]    # the oldest: the initial state

    def _publish_sensors(self, k: int, force_clock: bool) -> None:
        """Publish tick ``k``'s messages, stamped t_k.

        With ``sensor_delay`` the sensors (imu, foot_forces, joint_states) are the readings of
        that much before t_k; base_pose (the recorder's ground truth) is the world's now,
        stamped with its time (t_k without ``pipeline``; one tick before it with).  The effort
        of joint_states: the drives' torques at the end of the newest step.
        """
        stamp = stamp_msg(k * self.period_ns)
        if self.p['publish_clock'] and (force_clock or k % self.p['clock_every'] == 0):
            self._m_clock.clock = stamp
            self.pub_clock.publish(self._m_clock)
        pl = self.plant
        delayed = self._delayed(k)
        # the sensors nobody listens to (no compensator, no recorder) cost nothing
        if self.pub_imu.get_subscription_count():
            self._publish_imu(stamp, *(delayed[3:] if delayed else pl.imu()))
        if self.pub_pose.get_subscription_count() and k == self.tick + self.lead:
            self._publish_pose(self._stamp())
        if self.pub_forces.get_subscription_count():
            self._m_forces.header.stamp = stamp
            forces = delayed[2] if delayed else pl.transducer_forces()
            self._m_forces.effort = array('d', forces.tolist())
            self.pub_forces.publish(self._m_forces)
        q_c, dq = delayed[:2] if delayed else pl.joint_state()
        js = self._m_state
        js.header.stamp = stamp
        js.position = array('d', q_c.tolist())
        js.velocity = array('d', dq.tolist())
        js.effort = array('d', self.applied.tolist())
        self.pub_state.publish(js)
        self._sent = (k * self.period_ns, time.perf_counter(), set())

    def _publish_imu(self, stamp, gyro, acc, quat) -> None:
        imu = self._m_imu
        imu.header.stamp = stamp
        o, av, la = imu.orientation, imu.angular_velocity, imu.linear_acceleration
        o.w, o.x, o.y, o.z = quat.tolist()
        av.x, av.y, av.z = gyro.tolist()
        la.x, la.y, la.z = acc.tolist()
        self.pub_imu.publish(imu)

    def _publish_pose(self, stamp) -> None:
        pos, bq = self.plant.base_pose()
        ps = self._m_pose
        ps.header.stamp = stamp
        pp, q = ps.pose.position, ps.pose.orientation
        pp.x, pp.y, pp.z = pos.tolist()
        q.w, q.x, q.y, q.z = bq.tolist()
        self.pub_pose.publish(ps)

    # ------------------------------------------------------------------ stepping
    def advance(self, torques: np.ndarray) -> bool:
        """Step the plant one tick with the valve demands ``torques`` (COORDS); False when done."""
        if self.finished:
            return False
        if self.tick % 100 == 0 and not self.check_command_publishers():   # every 0.2 s
            return False
        d = self.p['duration']
        if d > 0.0 and (self.tick + 1) * self.period_ns > int(round(d * 1e9)):
            self.finished = True
            self.get_logger().info(f'duration {d:g} s reached at tick {self.tick}: '
                                   'stopped stepping')
            self._wall_end = time.perf_counter()
            if not self.done.done():
                self.done.set_result(self.fell)
            if self.p['result_file']:
                Path(self.p['result_file']).write_text(json.dumps(self.result(), indent=2))
            return False
        now_ns = self.tick * self.period_ns
        while self.pushes_due and self.pushes_due[0][0] <= now_ns:
            self._apply_push(*self.pushes_due.pop(0)[1:])
        if self._wall_start is None:
            self._wall_start = time.perf_counter()
        if self.n_delay:
            for _ in range(self.n_sub):
                self.plant.step(torques, 1)
                self.past.append(self._reading())
        else:
            self.plant.step(torques, self.n_sub)
        why = self.plant.instability()
        if why is not None:
            self._stop_unstable(why)
            return False
        self.applied = self.plant.torques
        self.tick += 1
        if not self.fell and self.plant.fallen():
            self.fell = True
            self.fall_time = self.sim_time
            self.get_logger().warning(f'the biped has fallen at t = {self.sim_time:.3f} s '
                                      '(pelvis low or trunk tilted over 45 deg); '
                                      'still stepping')
        return True

    def _stop_unstable(self, why: str) -> None:
        """End the run: the simulation is void from this tick on (reported, not carried on)."""
        self.unstable = f'simulation unstable at t = {self.sim_time:.3f} s: {why}'
        self.finished = True
        self._wall_end = time.perf_counter()
        self.get_logger().error(f'{self.unstable}; stopped stepping')
        if self.p['result_file']:
            Path(self.p['result_file']).write_text(json.dumps(self.result(), indent=2))
        if not self.done.done():
            self.done.set_result(UNSTABLE_STATUS)

    def check_command_publishers(self) -> bool:
        """Stop the run if joint_commands has more publishers than ``command_publishers``.

        Return whether the run may go on.  A rogue publisher's command for a tick would count
        if it came first (lock-step takes the first of each drive and tick), so the run could
        no longer be trusted: it ends, named, rather than walk on silently.
        """
        need = self.p['command_publishers']
        if not need or self.interference is not None:
            return self.interference is None
        n = self.sub_cmd.get_publisher_count()
        if n <= need:
            return True
        nodes = sorted(f"{i.node_namespace.rstrip('/')}/{i.node_name}"
                       for i in self.get_publishers_info_by_topic(self.sub_cmd.topic_name))
        self.counters['extra_command_publishers'] = n - need
        self.interference = (f'joint_commands has {n} publishers, {need} expected (one per '
                             f"servo): {', '.join(nodes)}")
        self.finished = True
        self._wall_end = time.perf_counter()
        self.get_logger().error(f'{self.interference}; stopped stepping at t = '
                                f'{self.sim_time:.3f} s')
        if self.p['result_file']:
            Path(self.p['result_file']).write_text(json.dumps(self.result(), indent=2))
        if not self.done.done():
            self.done.set_result(INTERFERENCE_STATUS)
        return False

    def _on_first(self) -> None:
        """Publish tick 0 once the expected subscribers of /clock and joint_states matched."""
        need = ((self.pub_clock, self.p['start_clock_subscribers']),
                (self.pub_state, self.p['start_state_subscribers']))
        if any(pub.get_subscription_count() < n for pub, n in need) \
                or self.sub_push.get_publisher_count() < self.p['start_push_publishers']:
            return                          # a node still joining would miss the first ticks
        self._first.cancel()
        self._first_done = True
        self.publish_tick(in_flight=True)
        if self.p['mode'] == 'realtime':
            if self.p['realtime_start'] == 'matched':
                self._start_realtime()
            else:
                self._hold.reset()

    def _start_realtime(self) -> None:
        """Start the world: tick 0 is now on the wall clock, the stepping timer runs."""
        self._hold.cancel()
        self._rt_t0 = time.perf_counter() - self.tick * self.period_ns / 1e9
        self._rt.reset()

    def _on_hold(self) -> None:
        """Realtime, before every drive answered tick 0: publish tick 0 again (late joiners)."""
        if self._rt_t0 is None and not self.finished:
            self.publish_tick(force_clock=True, in_flight=True)

    def _on_kick(self) -> None:
        """Re-publish the current tick (and /clock) when lock-step has not advanced for a while.

        Before the first full command set this lets late-joining servos catch tick 0; later
        it lets a node that joined the DDS graph late (a program publisher that missed the
        /clock messages making its next window due) catch up, instead of a deadlock.  Servos
        answer a repeated tick without stepping, so the run is the same.
        """
        if self.finished:
            self._kick.cancel()
            return
        if self.tick == self._kick_tick and self._first_done:
            if self.tick > 0:
                self.counters['stalls'] += 1
                missing = sorted(set(COORDS) - set(self.pending))
                self.get_logger().warning(
                    f'tick {self.tick} (t = {self.sim_time:.3f} s): no command from {missing} '
                    f'for {KICK_PERIOD:g} s; re-publishing the tick', throttle_duration_sec=5.0)
            self.publish_tick(force_clock=True, in_flight=True)
        self._kick_tick = self.tick

    def stepping_wall_s(self) -> float | None:
        """Return the wall time (s) from the first step to the end (or to now)."""
        if self._wall_start is None:
            return None
        end = self._wall_end if self._wall_end is not None else time.perf_counter()
        return end - self._wall_start

    def result(self) -> dict:
        """Return the run's figures: ticks, sim time, stepping wall time, RTF, fallen, latency."""
        w = self.stepping_wall_s()
        return {'ticks': self.tick, 'sim_time': self.sim_time, 'wall_s': w,
                'real_time_factor': self.sim_time / w if w else None, 'fallen': bool(self.fell),
                'fall_time': self.fall_time,
                'tick_latency_s': self.latency_percentiles(),
                'pushes': [{'t': t, 'body': b, 'force': f} for t, b, f in self.push_log],
                'rejected_messages': self.counters['rejected_messages'],
                'stale_commands': self.counters['stale_commands'],
                'conflicting_commands': self.counters['conflicting_commands'],
                'overrun_ticks': self.counters['overrun_ticks'],
                'late_command_ticks': self.counters['late_command_ticks'],
                'pipeline': bool(self.lead),
                'unstable': self.unstable, 'interference': self.interference}

    def latency_percentiles(self) -> dict:
        """Return the tick latency p50 and p99 (s) measured so far (None when no tick)."""
        if not self.latencies:
            return {'p50': None, 'p99': None, 'ticks': 0}
        a = np.asarray(self.latencies)
        return {'p50': float(np.percentile(a, 50)), 'p99': float(np.percentile(a, 99)),
                'ticks': len(a)}

    def _on_realtime(self) -> None:
        """Step every tick due by the wall clock since tick 0; publish the newest."""
        due = int(round((time.perf_counter() - self._rt_t0) * 1e9 / self.period_ns))
        n = due - self.tick
        if n <= 0:
            return                               # the timer came early: the world is ahead
        first = self.tick
        for _ in range(n):
            self._due_commands()
            late = int(self.newest_ns.min()) < self.tick * self.period_ns
            if late:
                self.counters['late_command_ticks'] += 1    # some drive's is of an older tick
            if not self.advance(self._held() if late else self.newest):
                break
        stepped = self.tick - first
        if stepped == 0 or self.unstable:
            return
        # the newest of the ticks stepped goes out, also when the run ended among them; with
        # pipeline after an overrun the world's tick too, whose readings went out with none
        self.counters['overrun_ticks'] += stepped - 1
        ce = self.p['clock_every']           # a /clock due on a skipped tick goes out now
        self.publish_tick(force_clock=self.tick // ce != first // ce, in_flight=stepped > 1)

    # ------------------------------------------------------------------ input
    def on_command(self, msg: JointState) -> None:
        """Take one servo's torque; in lockstep step once all 8 of the tick are in.

        Rejected (counted): no or unknown drives, a drive twice, lengths that differ, NaN,
        inf or a torque beyond ``limits.max_torque`` (config/biped.yaml), a bad stamp.  A
        second command for a drive and tick already commanded is a duplicate (same torque)
        or a conflict (another torque: a second publisher?); the first one counts.
        """
        names = list(msg.name)
        if not names:
            return self.reject('joint_commands: no drive named')
        unknown = [n for n in names if n not in self.index]
        if unknown:
            return self.reject(f'joint_commands: unknown drive(s) {unknown[:3]}')
        if len(set(names)) != len(names):
            return self.reject('joint_commands: a drive named twice')
        if len(msg.effort) != len(names):
            return self.reject(f'joint_commands: {len(names)} names but {len(msg.effort)} '
                               'efforts')
        rates = msg.velocity
        if len(rates) not in (0, len(names)):
            return self.reject(f'joint_commands: {len(names)} names but {len(rates)} '
                               'velocities (the demands\' rates)')
        if not bounded(rates, VALUE_LIMIT):
            return self.reject('joint_commands: NaN, inf or implausible demand rates')
        lim = self.limits.max_torque
        if not all(-lim <= v <= lim for v in msg.effort):
            return self.reject(f'joint_commands: NaN, inf or a torque beyond {lim:g} N m')
        ns = valid_stamp_ns(msg.header.stamp)
        if ns is None:
            return self.reject('joint_commands: stamp before 0 or nanosec >= 1e9')
        sent = getattr(self, '_sent', None)
        if sent is not None and ns == sent[0]:     # tick latency: state out -> all 8 back
            sent[2].update(names)
            if len(sent[2]) == len(COORDS):
                self.latencies.append(time.perf_counter() - sent[1])
                self._sent = None
        if self.p['mode'] == 'realtime':
            if ns > self.tick * self.period_ns + STORE_HORIZON_NS:
                # a future stamp would make every later command of the drive look stale
                self.counters['early_commands'] += 1
                return
            due = ns <= self.tick * self.period_ns      # else for a tick not stepped yet
            for i, (n, v) in enumerate(zip(names, msg.effort)):
                k = self.index[n]
                r = float(rates[i]) if len(rates) else 0.0
                if ns < self.newest_ns[k]:
                    self.counters['stale_commands'] += 1
                elif due:
                    self.newest[k], self.newest_rate[k], self.newest_ns[k] = float(v), r, ns
                elif len(self.ahead) < MAX_AHEAD:
                    self.ahead.append((ns, k, float(v), r))
                else:
                    self.counters['early_commands'] += 1
            if self._rt_t0 is None and self._first_done and bool(np.all(self.newest_ns >= 0)):
                self.started = True              # every drive answered tick 0: release it
                self._start_realtime()
            return
        now = self.tick * self.period_ns
        if ns == now - self.period_ns and self.tick > 0:
            self._compare(names, msg.effort, self.answered)   # the tick just stepped
            return
        if self.lead and ns == now + self.period_ns:     # pipeline: the next tick's
            have = self.pending_next
        elif ns == now:
            have = self.pending
        else:
            self.counters['stale_commands'] += 1
            return
        for n, v in self._compare(names, msg.effort, have):
            have[n] = v
        while len(self.pending) == len(COORDS) and not self.finished:
            tq = np.array([self.pending[n] for n in COORDS])
            self.answered, self.pending, self.pending_next = self.pending, self.pending_next, {}
            self.started = True
            if not self.advance(tq):
                break
            self.publish_tick()

    def _due_commands(self) -> None:
        """Realtime: make the commands parked for the tick about to be stepped the newest."""
        if not self.ahead:
            return
        now = self.tick * self.period_ns
        keep = []
        for ns, k, v, r in sorted(self.ahead):
            if ns > now:
                keep.append((ns, k, v, r))
            elif ns >= self.newest_ns[k]:
                self.newest[k], self.newest_rate[k], self.newest_ns[k] = v, r, ns
        self.ahead = keep

    def _held(self) -> np.ndarray:
        """Realtime: the demands for the tick about to be stepped from the newest commands.

        A drive whose newest command is of an older tick (it came late) holds it to first
        order (``command_hold``, blocks.servo.held_demand); one that has not commanded yet
        (``realtime_start: matched``) commands zero.
        """
        now = self.tick * self.period_ns
        if self.p['command_hold'] == 'zero_order':
            return self.newest
        lim = self.limits.max_torque
        return np.array([held_demand(v, r, (now - ns) * 1e-9 if ns >= 0 else 0.0, limit=lim)
                         for v, r, ns in zip(self.newest.tolist(), self.newest_rate.tolist(),
                                             self.newest_ns.tolist())])

    def _compare(self, names, efforts, have: dict) -> list:
        """Return the (drive, torque) not in ``have``; count duplicates and conflicts."""
        fresh = []
        for n, v in zip(names, efforts):
            v = float(v)
            old = have.get(n)
            if old is None:
                fresh.append((n, v))
            elif old == v:
                self.counters['duplicate_commands'] += 1
            else:
                self.counters['conflicting_commands'] += 1
                self.get_logger().warning(
                    f'joint_commands: two torques for {n} at one tick ({old:g}, {v:g} N m): '
                    'a second publisher? the first one counts', throttle_duration_sec=1.0)
        return fresh

    def on_push(self, msg: WrenchStamped) -> None:
        """Apply the push's force to the named body for push_duration, from its stamp on.

        Rejected (counted): an unknown body, NaN or inf, a force beyond
        ``limits.max_push_force`` (config/biped.yaml), a bad stamp, a stamp after the end of
        the run; beyond MAX_PENDING_PUSHES held ahead, a push is dropped (``dropped_pushes``).
        """
        body = msg.header.frame_id
        bid = mujoco.mj_name2id(self.plant.model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid <= 0:
            return self.reject(f'push: no body {body[:40]!r} in the model')
        f = msg.wrench.force
        force = np.array([f.x, f.y, f.z], dtype=float)
        if not np.all(np.isfinite(force)):
            return self.reject('push: NaN or inf force')
        lim = self.limits.max_push_force
        if float(np.linalg.norm(force)) > lim:
            return self.reject(f'push: {float(np.linalg.norm(force)):.3g} N, beyond the '
                               f'limit of {lim:g} N')
        ns = valid_stamp_ns(msg.header.stamp)
        if ns is None:
            return self.reject('push: stamp before 0 or nanosec >= 1e9')
        d = self.p['duration']
        if d > 0.0 and ns > int(round(d * 1e9)):
            return self.reject(f'push: stamped t = {ns * 1e-9:.3f} s, after the end of the run')
        if ns > self.tick * self.period_ns:
            if len(self.pushes_due) >= MAX_PENDING_PUSHES:
                self.counters['dropped_pushes'] += 1
                return
            self.pushes_due.append((ns, body, force))
            self.pushes_due.sort(key=lambda x: x[0])
            return
        if ns > 0 and ns < self.tick * self.period_ns:
            self.get_logger().warning(f'push stamped t = {ns * 1e-9:.3f} s arrived at '
                                      f't = {self.sim_time:.3f} s: applied now')
        self._apply_push(body, force)

    def _apply_push(self, body: str, force: np.ndarray) -> None:
        self.plant.push(body, force, self.p['push_duration'])
        self.counters['pushes'] += 1
        self.push_log.append((self.sim_time, body, force.tolist()))
        self.get_logger().info(f'push {force.tolist()} N on {body} for '
                               f"{self.p['push_duration']:g} s at t = {self.sim_time:.3f} s")

    def _diagnostics(self) -> None:
        level, message = DiagnosticStatus.OK, 'ok'
        self.check_command_publishers()
        if self.fell:
            level, message = DiagnosticStatus.WARN, 'the biped has fallen'
        if self.interference:
            level, message = DiagnosticStatus.ERROR, self.interference
        self.publish_diagnostics(level, message, values={
            'ticks': self.tick, 'sim_time': f'{self.sim_time:.6f}', 'fallen': self.fell,
            'started': self.started,
            'finished': self.finished, 'mode': self.p['mode']})


def main(args=None) -> int:
    """Run the plant_simulator node (with exit_when_done: 0 upright at the end, 3 fallen)."""
    return run_node(PlantSimulator, args, __doc__, PARAMS, until=_done_when_asked)


def _done_when_asked(node: PlantSimulator):
    """Return the future that ends the process: the end of the duration with exit_when_done."""
    return node.done if node.p['exit_when_done'] else None


if __name__ == '__main__':
    raise SystemExit(main())
