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

"""compensator: the compensating-moment block of Fig. 18 (eqs. 19-30, fed by eqs. 35-39).

Each ``joint_states`` message is one control tick; at its gait time ``t - t0`` (clamped at 0)
the node publishes the compensating moments dM of the 8 drives (COORDS order), computed by the
reference loop's classes (biped_control.run.control_loop):

* ``mode = gyro``: :meth:`GyroCompensation.moments` (eqs. 19-30) with the measured joint
  angles and rates and the anchor foot's tipping from the newest ``imu`` (trunk orientation,
  gyro in the IMU site frame, as :meth:`biped_control.plant.simulation.Plant.imu`);
* ``mode = transducer``: the newest ``transducer_feedback`` (dpsi'', dtheta'' of eqs. 37-39)
  through eq. 30, :meth:`Compensator.moments_from_increments` with ``gain = -1`` (the moments
  that cancel the measured increments), as :class:`TransducerCompensation` does; zero while
  a pad of the anchor foot is unloaded (the method then does not hold);
* ``mode = auto``: the transducer path while the transducer block reports all pads of the
  anchor loaded, the gyro path otherwise ("at some greater perturbation, when the foot starts
  to separate from the support, the gyroscope version finds its application").

A ``gait_command`` (geometry_msgs/Vector3Stamped: S, T) switches A(t), B and the ideal
synergy to another of ``synergy_library`` at the step boundary where the function generators
switch, by the larger share of the blend (programs.dominant).

``enabled = false`` publishes zeros.  Without an IMU reading (gyro path) or a transducer
reading (transducer path) the node publishes zeros and counts the tick (``imu_missing``,
``feedback_missing``).

Timing: with ``sync`` (launch_graph sets it in lock-step) the node computes tick k only
once it holds that tick's ``joint_states``, ``imu`` (gyro, auto) and ``transducer_feedback``
(transducer, auto), all stamped with t_k, in whatever order they arrive; the servos, with
their ``sync_compensation``, wait in turn for the dM stamped t_k.  So dM acts in the tick it
was measured in, and a lock-step run repeats exactly in either launch mode.  Without
``sync`` (real time, or a node run alone) it computes on each ``joint_states`` with the
newest inputs it has.

Topics: subscribes ``joint_states`` (sensor_msgs/JointState), ``imu`` (sensor_msgs/Imu),
``transducer_feedback`` (sensor_msgs/JointState, see transducer_feedback); publishes
``compensation`` (sensor_msgs/JointState: name = COORDS, effort = dM [N m], header.stamp =
the tick's stamp).
"""

from __future__ import annotations

from geometry_msgs.msg import Vector3Stamped
import numpy as np
from sensor_msgs.msg import Imu, JointState

from ..blocks.compensation import CompensationParams, GyroCompensation
from ..blocks.program import FunctionGenerators
from ..names import COORDS
from .common import (BipedNode, check_imu, check_joint_states, count_sequence, load_synergy,
                     ParameterSpec, QOS_CONTROL, run_node, stamp_ns, stamp_seconds,
                     TickJoin, TickSequence, valid_stamp_ns, VALUE_LIMIT)
from .programs import dominant, FEEDBACK_FIELDS, make_schedule, switch_to

_DEFAULT = CompensationParams()
MODES = ('gyro', 'transducer', 'auto')

PARAMS = (
    ParameterSpec('synergy_file', '', 'synergy.npz (ideal synergy, A(t) of eq. 28, B of 25)',
                  read_only=True),
    ParameterSpec('mode', 'transducer', 'which compensation path (the gyro path turns the '
                  'walker over long walks: docs/bench/closed_loop.md)', choices=MODES),
    ParameterSpec('c0', _DEFAULT.c0, 'eq. 19 weight of the angle deviation (1/s^2 units)',
                  lo=0.0, hi=1e6, read_only=True),
    ParameterSpec('c1', _DEFAULT.c1, 'eq. 19 weight of the rate deviation (1/s units)',
                  lo=0.0, hi=1e6, read_only=True),
    ParameterSpec('c2', _DEFAULT.c2, 'eq. 19 weight of the acceleration deviation',
                  lo=0.0, hi=1e6, read_only=True),
    ParameterSpec('tau', _DEFAULT.tau, 'interval (s) of eq. 21 after which J vanishes',
                  lo=1e-4, hi=10.0, read_only=True),
    ParameterSpec('deviations', _DEFAULT.deviations, 'what enters the measured beta of eq. 25 '
                  '(both: joints and foot tipping as printed; tipping; internal: joints only)',
                  choices=('both', 'tipping', 'internal'), read_only=True),
    ParameterSpec('gain', _DEFAULT.gain, 'factor on the moments of eq. 30 (both paths)',
                  lo=0.0, hi=2.0, read_only=True),
    ParameterSpec('enabled', True, 'publish dM (false: zeros)'),
    ParameterSpec('sync', False, 'compute a tick only with that tick\'s imu and transducer '
                  'feedback (lock-step: same-tick dM whatever the arrival order); false: with '
                  'the newest of each', read_only=True),
    ParameterSpec('t0', 0.0, 'clock time (s) of the first left heel strike: the gait start',
                  lo=0.0, hi=1e9, read_only=True),
    ParameterSpec('synergy_library', '', 'comma-separated synergy files of other (S, T) that '
                  'gait_command may select (an index.json: its files)', read_only=True),
)

_LOADED = FEEDBACK_FIELDS.index('all_loaded')
_DDPSI = FEEDBACK_FIELDS.index('ddpsi')
_DDTHETA = FEEDBACK_FIELDS.index('ddtheta')


class CompensatorNode(BipedNode):
    """Publish the compensating moments dM per tick (gyro, transducer or automatic path)."""

    def __init__(self, **kwargs):
        """Declare the parameters, build the reference compensation, subscribe and publish."""
        super().__init__('compensator', PARAMS, **kwargs)
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        self.synergy = syn = load_synergy(self.p['synergy_file'])
        self.params = CompensationParams(c0=self.p['c0'], c1=self.p['c1'], c2=self.p['c2'],
                                         tau=self.p['tau'], deviations=self.p['deviations'],
                                         gain=self.p['gain'])
        # per synergy: (GyroCompensation: eqs. 19-30 along it, its FunctionGenerators)
        self.blocks = {id(syn): (GyroCompensation(syn, self.params),   # ValueError on a bad
                                 FunctionGenerators(syn, 0.0))}        # eq. 24
        if self.p['mode'] in ('gyro', 'auto') and self.params.deviations != 'internal':
            self.blocks[id(syn)][0].nominal_tipping()   # now, not in the first tick's callback
        self.schedule, self.library = make_schedule(self)
        self.switch_time = None
        self.imu = None            # (gyro (3,), quaternion w x y z (4,))
        self.feedback = None       # the seven FEEDBACK_FIELDS values
        self.join = TickJoin(self, ('imu', 'feedback'), 'conflicting_inputs')  # sync
        self.ticks = 0
        self.sequence = TickSequence()
        self.newest_ns = None      # the newest tick (gait commands stamped before it: late)
        self.path = 'none'
        self.dM = np.zeros(len(COORDS))
        self.counters.update(imu_missing=0, feedback_missing=0, gyro_ticks=0,
                             transducer_ticks=0, zero_ticks=0, late_states=0, early_states=0,
                             resyncs=0, conflicting_inputs=0, dropped_future=0)
        self.pub = self.create_publisher(JointState, 'compensation', QOS_CONTROL)
        # imu only while a path that reads it can run: the plant publishes (and reads) its
        # IMU only for a subscriber, so the transducer path costs no imu message per tick
        self.sub_imu = None
        self._subscribe_imu()
        self.add_post_set_parameters_callback(lambda _: self._subscribe_imu())
        self.create_subscription(JointState, 'transducer_feedback', self.on_feedback,
                                 QOS_CONTROL)
        self.create_subscription(JointState, 'joint_states', self.on_state, QOS_CONTROL)
        self.create_subscription(Vector3Stamped, 'gait_command', lambda m: switch_to(self, m),
                                 QOS_CONTROL)
        self.create_timer(1.0, lambda: self.publish_diagnostics(values={
            'ticks': self.ticks, 'path': self.path, 'mode': self.p['mode'],
            'switch_time': self.switch_time,
            'max_abs_dM': f'{float(np.max(np.abs(self.dM))):.6g}'}))

    def _subscribe_imu(self) -> None:
        """Subscribe ``imu`` once the mode is one that reads it (gyro, auto); kept then."""
        if self.sub_imu is None and self.p['mode'] in ('gyro', 'auto'):
            self.sub_imu = self.create_subscription(Imu, 'imu', self.on_imu, QOS_CONTROL)

    def on_imu(self, msg: Imu) -> None:
        """Keep the newest gyro rate and trunk orientation."""
        checked = check_imu(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        self.imu = checked
        self._arrived('imu', msg, self.imu)

    def on_feedback(self, msg: JointState) -> None:
        """Keep the newest transducer feedback (FEEDBACK_FIELDS by name, in effort)."""
        if list(msg.name) != list(FEEDBACK_FIELDS):
            return self.reject(f'transducer_feedback: names must be {list(FEEDBACK_FIELDS)}')
        if len(msg.effort) != len(FEEDBACK_FIELDS):
            return self.reject(f'transducer_feedback: {len(msg.effort)} values, expected '
                               f'{len(FEEDBACK_FIELDS)}')
        v = np.asarray(msg.effort, float)
        if not np.all(np.abs(v) <= VALUE_LIMIT) or v[_LOADED] not in (0.0, 1.0):
            return self.reject('transducer_feedback: NaN, inf, implausible values or '
                               'all_loaded not 0/1')
        if valid_stamp_ns(msg.header.stamp) is None:
            return self.reject('transducer_feedback: stamp before 0 or nanosec >= 1e9')
        self.feedback = v
        self._arrived('feedback', msg, v)

    def _arrived(self, kind: str, msg, value) -> None:
        """Sync mode: file ``value`` under its tick and compute that tick if it is complete."""
        if not self.p['sync']:
            return
        ns = stamp_ns(msg.header.stamp)
        if kind == 'state':
            self.join.wait(ns, value)                   # computed once its inputs are in
            self._drain()
        elif self.join.file(kind, ns, value, self.newest_ns):
            self._drain()

    def _needs(self) -> tuple:
        if not self.p['enabled']:
            return ()
        return {'gyro': ('imu',), 'transducer': ('feedback',),
                'auto': ('imu', 'feedback')}[self.p['mode']]

    def _drain(self) -> None:
        """Compute and publish the parked ticks whose inputs of the mode are in, oldest first.

        In the order of the ticks (``TickJoin``: with the plant's ``pipeline`` two ticks are
        in flight, and their IMU, feedback and state messages may arrive interleaved).
        """
        kinds = self._needs()
        for ns, (q, dq, stamp) in self.join.ready(kinds):
            inputs = dict(zip(kinds, self.join.take(ns, kinds, keep=True)))   # for a repeat
            self.imu = inputs.get('imu', self.imu)
            self.feedback = inputs.get('feedback', self.feedback)
            self._publish(q, dq, stamp)

    def choose_path(self) -> str:
        """Return the path of this tick: 'gyro', 'transducer' or 'none' (zero dM)."""
        mode = self.p['mode']
        if not self.p['enabled']:
            return 'none'
        loaded = self.feedback is not None and self.feedback[_LOADED] == 1.0
        if mode == 'transducer' or (mode == 'auto' and loaded):
            if self.feedback is None:
                self.counters['feedback_missing'] += 1
                return 'none'
            return 'transducer' if loaded else 'none'
        if self.imu is None:
            self.counters['imu_missing'] += 1
            return 'none'
        return 'gyro'

    def compute(self, t: float, q: np.ndarray, dq: np.ndarray, path: str) -> np.ndarray:
        """Return dM (8,) at clock time ``t`` on ``path`` with the newest sensor data."""
        syn, tg = dominant(self.schedule, t)
        if id(syn) not in self.blocks:
            self.blocks[id(syn)] = (GyroCompensation(syn, self.params),
                                    FunctionGenerators(syn, 0.0))
        block, fg = self.blocks[id(syn)]
        anchor = fg.anchor(tg)
        if path == 'gyro':
            gyro, quat = self.imu
            return block.moments(tg, anchor, q, dq, gyro, quat, fg, tg)
        if path == 'transducer':
            comp = block.comp[anchor]
            return self.params.gain * comp.moments_from_increments(
                float(self.feedback[_DDPSI]), float(self.feedback[_DDTHETA]), t=tg, gain=-1.0)
        return np.zeros(len(COORDS))

    def on_state(self, msg: JointState) -> None:
        """One control tick: publish dM stamped with the tick."""
        checked = check_joint_states(msg)
        if isinstance(checked, str):
            return self.reject(checked)
        q, dq = checked
        if count_sequence(self, self.sequence, stamp_ns(msg.header.stamp)) in ('late', 'early'):
            return
        if self.p['sync']:
            self._arrived('state', msg, (q, dq, msg.header.stamp))
            return
        self._publish(q, dq, msg.header.stamp)

    def _publish(self, q: np.ndarray, dq: np.ndarray, stamp) -> None:
        """Compute dM for the tick at ``stamp`` with the current inputs; publish it."""
        path = self.choose_path()
        dM = self.compute(stamp_seconds(stamp), q, dq, path)
        if not np.all(np.isfinite(dM)):
            self.reject('computed dM is not finite; published zeros')
            dM, path = np.zeros(len(COORDS)), 'none'
        self.path = path
        self.counters[f'{path}_ticks' if path != 'none' else 'zero_ticks'] += 1
        self.ticks += 1
        self.dM = dM
        out = JointState(name=list(COORDS), effort=[float(v) for v in dM])
        out.header.stamp = stamp
        self.pub.publish(out)


def main(args=None) -> int:
    """Run the compensator node."""
    return run_node(CompensatorNode, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
