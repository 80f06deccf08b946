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

"""Synthesis: the paper's methods computed ahead of the walk, with no ROS.

The kinematic algorithm of the legs from human data or footprint paths (gait, biometric), the
ZMP equations of the MuJoCo model (zmp), the dynamic algorithm that makes the compensating trunk
motion repeat (synergy: eqs. 1-18, Fig. 7), the stability margin (stability: eqs. 68-84), the
new ideal synergy for large deviations (replanning: eqs. 40-67; analytic_synergy: eq. 58, Fig.
11), and the command that writes the synergy files, the figures and the (S, T) map
(synthesize).  Its output is the synergy file (biped_control.synergy_file) that every block of
Fig. 18 loads.
"""
