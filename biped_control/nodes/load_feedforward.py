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

"""load_feedforward: the "proper signal generator" of Fig. 18 (equivalent inputs K_j(t)).

"As the biped locomotion system is moved, forced by the kinematic dynamic algorithm, it is
possible to solve the servo loads F_Lj(t) analytically, assuming that the system obeys the
algorithm.  Transforming the F_Lj(t) in the equivalent input signal K_j(t) is accomplished and
the result is superimposed upon the signal phi_j(t)."  The loads come from the synergy file
(inverse dynamics along the program, synthesis.zmp.ZmpDynamics.joint_loads); the transform
is the exact inverse of the servo model (biped_control.blocks.servo.equivalent_input) with the same
servo parameters as the joint servos (biped_control.blocks.program.drive_servo_params).

Topic: ``feedforward`` (trajectory_msgs/JointTrajectory, QOS_PROGRAM): joint_names = the 8
drives (model.COORDS); per point, positions = K_j [rad], velocities = K_j' [rad/s] (by
differences), effort = F_Lj [N m]; published for a window ahead of the clock, driven by
``/clock`` as the function generators are (programs.ProgramClock).

With ``load_estimate`` (a time constant in s; 0: off) the node also subscribes
``foot_forces`` and scales every F_Lj by the load estimate: the ratio of the transducers'
total to the vertical ground force the synergy plans at that phase, low-passed
(biped_control.blocks.load_estimate.LoadEstimator).  Each window carries the estimate of its
publication, so K_j follows a model error within about a publish period plus the time
constant.  Bad foot_forces messages are rejected and counted.
"""

from __future__ import annotations

from geometry_msgs.msg import Vector3Stamped
import numpy as np
from sensor_msgs.msg import JointState
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from ..blocks.load_estimate import LoadEstimator, planned_at, planned_vertical_force
from ..blocks.program import LoadProgram
from ..plant.model import BipedModel, COORDS
from ..blocks.servo import equivalent_input
from . import cdr
from .common import (BipedNode, check_foot_forces, load_synergy, ParameterSpec, QOS_CONTROL,
                     QOS_PROGRAM, run_node, stamp_ns)
from .programs import (grid_start, knots_ns, make_schedule, PROGRAM_PARAMS, ProgramClock,
                       SERVO_PARAMS, servo_bank, switch_to, window_rule)


PARAMS = PROGRAM_PARAMS + SERVO_PARAMS + (
    ParameterSpec('load_estimate', 0.0, 'time constant (s) of the load estimate from '
                  'foot_forces that scales F_Lj (0: off, the model\'s loads)', lo=0.0, hi=10.0,
                  read_only=True),
)


class LoadFeedforward(BipedNode):
    """Publish K_j(t) and F_Lj(t) of the 8 drives for a window ahead of the clock."""

    rules = (window_rule,)

    def __init__(self, **kwargs):
        """Declare the parameters, load the synergy and the servo model, start the timer."""
        super().__init__('load_feedforward', PARAMS, **kwargs)
        if not self.p['synergy_file']:
            raise ValueError('parameter synergy_file is required')
        self.synergy = load_synergy(self.p['synergy_file'])
        self.loads = LoadProgram(self.synergy)
        self._programs = {}
        self.schedule, self.library = make_schedule(self)
        self.switch_time = None
        self.servo = servo_bank(self, self.synergy)
        self.pub = self.create_publisher(JointTrajectory, 'feedforward', QOS_PROGRAM)
        self.create_subscription(Vector3Stamped, 'gait_command', lambda m: switch_to(self, m),
                                 QOS_CONTROL)
        self.saturated = 0
        self.scale = 1.0                 # the load estimate (1: the model's loads)
        self.estimator = None
        if self.p['load_estimate'] > 0.0:
            self._bm, self._planned, self._ns_forces = BipedModel(), {}, None
            self.estimator = LoadEstimator(self.synergy, self._bm, self.p['load_estimate'],
                                           planned=self.planned(self.synergy))
            self.create_subscription(JointState, 'foot_forces', self.on_forces, QOS_CONTROL)
        self.program_clock = ProgramClock(self)
        self.program_clock.publish()   # at once: a lock-step plant waits for the first program
        self.create_timer(1.0, lambda: self.publish_diagnostics(
            values={'windows_with_saturation': self.saturated,
                    'switch_time': self.switch_time, 'load_scale': f'{self.scale:.4f}'}))

    def planned(self, syn) -> np.ndarray:
        """Return (cached) the vertical ground force [N] ``syn`` plans at its samples."""
        key = id(syn)
        if key not in self._planned:
            self._planned[key] = planned_vertical_force(syn, self._bm)
        return self._planned[key]

    def on_forces(self, msg: JointState) -> None:
        """Fold one tick's pad forces into the load estimate (the schedule's planned force)."""
        forces = check_foot_forces(msg)
        if isinstance(forces, str):
            return self.reject(forces)
        ns = stamp_ns(msg.header.stamp)
        if self._ns_forces is not None and ns <= self._ns_forces:
            return                                  # a re-published or an old tick
        dt = (ns - self._ns_forces) / 1e9 if self._ns_forces is not None else 0.0
        self._ns_forces = ns
        ref = sum(w * planned_at(syn, self.planned(syn), tau)
                  for syn, tau, w in self.schedule.parts(ns / 1e9))
        self.scale = self.estimator.fold(ref, float(np.sum(forces)), dt)

    def inputs(self, t_gait: np.ndarray, syn=None) -> tuple:
        """Return (K (n, 8), F_L (n, 8), valid (n, 8)) at gait times t_gait of ``syn``."""
        syn = self.synergy if syn is None else syn
        if syn is self.synergy:
            F, dF = self.loads.at(t_gait)
        else:
            F, dF = self._programs.setdefault(id(syn), LoadProgram(syn)).at(t_gait)
        if self.scale != 1.0:
            F, dF = self.scale * F, self.scale * dF
        dphi = syn.evaluate(t_gait, 1)
        K, valid = equivalent_input(F, dF, np.zeros_like(dphi), dphi, self.servo)
        return K, F, valid

    def scheduled_inputs(self, t_clock: np.ndarray) -> tuple:
        """Return (K, F_L, valid) at clock times: the schedule's synergies, blended at a switch.

        Before t0 the program holds its first point (gait time 0).
        """
        n = len(t_clock)
        K, F, valid = np.zeros((n, 8)), np.zeros((n, 8)), np.ones((n, 8), dtype=bool)
        parts = [self.schedule.parts(float(t)) for t in t_clock]
        if parts and all(len(p) == 1 and p[0][0] is parts[0][0][0] for p in parts):
            # one synergy over the whole window (no blend): every point at once; the same
            # elementwise arithmetic as point by point, so the same bits
            syn = parts[0][0][0]
            k, f, v = self.inputs(np.array([p[0][1] for p in parts]), syn)
            w = np.array([p[0][2] for p in parts])[:, None]
            K += w * k
            F += w * f
            valid &= v
            return K, F, valid
        for i, t in enumerate(t_clock):
            for syn, tau, w in self.schedule.parts(float(t)):
                k, f, v = self.inputs(np.array([tau]), syn)
                K[i] += w * k[0]
                F[i] += w * f[0]
                valid[i] &= v[0]
        return K, F, valid

    def window_bytes(self, now: float) -> bytes:
        """Return the window of equivalent inputs starting at clock time ``now`` (CDR bytes).

        Each knot holds K_j (positions), its rate (velocities) and the nominal load F_L
        (effort) of the eight drives; built with numpy (:mod:`.cdr`).
        """
        n = self.p['points']
        ns = knots_ns(now, self.p['window'], n, extra=1)   # one extra point each side: central
        h = (ns[1] - ns[0]) / 1e9
        K, F, valid = self.scheduled_inputs(ns / 1e9)      # differences at every point
        if not np.all(valid[1:-1]):
            self.saturated += 1
        dK = ((K[2:] - K[:-2]) / (2 * h))
        K, F, ns = K[1:-1], F[1:-1], ns[1:-1]
        return cdr.encode(int(ns[0]), COORDS, ns - ns[0], K, dK, effort=F)

    def window_at(self, now: float) -> JointTrajectory:
        """Return the window of equivalent inputs starting at clock time ``now``."""
        return deserialize_message(self.window_bytes(now), JointTrajectory)

    def publish_window(self, now_ns: int | None = None) -> None:
        """Publish the window starting on the publish grid (programs.grid_start)."""
        now_ns = self.program_clock.due_ns if now_ns is None else now_ns
        self.pub.publish(self.window_bytes(grid_start(now_ns, self.p['publish_period'])))


def main(args=None) -> int:
    """Run the load_feedforward node."""
    return run_node(LoadFeedforward, args, __doc__, PARAMS)


if __name__ == '__main__':
    raise SystemExit(main())
