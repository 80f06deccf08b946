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

"""The biped's names: the order of every array the package stores or exchanges.

The coordinates of the internal synergy (the paper's phi: the six joints of the function
generators of Fig. 18, then psi and theta), the frontal parallelogram's roll joints, the
three force transducers of each foot (Fig. 9) and the feet.  Plain tuples, so that a node
that only passes arrays along (the function generators, the servos, the replanner) needs
neither MuJoCo nor the model to name them; :mod:`biped_control.plant.model` builds the
MuJoCo biped with these names.
"""

#: The six joints driven by the function generators of Fig. 18 (ankle, knee, hip of each leg).
PROGRAM_JOINTS = ('l_ankle_pitch', 'l_knee', 'l_hip_pitch',
                  'r_ankle_pitch', 'r_knee', 'r_hip_pitch')
#: The compensating coordinates of the upper body: psi (trunk pitch) and theta (frontal tilt).
COMPENSATING = ('trunk_pitch', 'frontal')
#: All driven internal coordinates, in the order used by every array in the package.
COORDS = PROGRAM_JOINTS + COMPENSATING
#: The four roll joints of the frontal parallelogram (all equal theta).
ROLL_JOINTS = ('l_hip_roll', 'r_hip_roll', 'l_ankle_roll', 'r_ankle_roll')
#: The three vertical force transducers of each foot (heel A, toes B and C; Fig. 9).
TRANSDUCERS = ('A', 'B', 'C')
#: The feet: left and right.
SIDES = ('l', 'r')
#: The six transducers in the order of the foot_forces messages and of the plant's arrays.
TRANSDUCER_ORDER = tuple(f'{sd}_{nm}' for sd in SIDES for nm in TRANSDUCERS)
#: The seven values of the transducer block per tick (the transducer_feedback message's names).
FEEDBACK_FIELDS = ('M_x', 'M_y', 'dM_x', 'dM_y', 'ddpsi', 'ddtheta', 'all_loaded')
