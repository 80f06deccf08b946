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

"""The plant: the biped of config/biped.yaml as a MuJoCo model, and its simulation.

model builds the mechanism of Fig. 3 (segments from de Leva, the three force transducers per
foot of Fig. 9, the gyroscope) from the one parameter file; simulation steps it with the drive
torques and reads its sensors, as the plant_simulator node and the reference loop do.
"""
