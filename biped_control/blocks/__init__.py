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

"""The blocks of Fig. 18 as pure functions and classes, with no ROS.

The function generators and the load-estimate feedforward K_j (program), the pneumatic
phi_j-servos (servo), the pressure-transducer block (transducer: eqs. 35-39), the
compensating-moment block (compensation: eqs. 19-30) and the schedule that switches S and T at
a step boundary (schedule).  The nodes (biped_control.nodes) are thin adapters around them;
the reference loop (biped_control.run.control_loop) runs them in one process.

Beside them, the stability margin of the measured state along a synergy (margin: eqs.
68-74), which the stability_monitor node publishes.
"""
