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

"""Running the machine: the graph, the one-process reference loop, and what a run leaves.

launch_graph starts the node graph of Fig. 18 from the graph file (graph_config), composed or
one process per node, and watches it; control_loop is the same loop in one process without ROS
(the reference the graph reproduces); recording, summary, plots and video turn the bag of a run
into its run folder (summary.json, figures, the walk as a video and as markers).
"""
