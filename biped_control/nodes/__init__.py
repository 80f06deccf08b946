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

"""The rclpy nodes of Fig. 18: thin adapters around the pure core.

One module per node kind (function_generator, load_feedforward, joint_servo, plant_simulator,
transducer_feedback, compensator; each a class plus ``main()`` for ``ros2 run``), plus the
launcher's own scenario and recorder nodes.  A node declares and validates its parameters,
checks and converts its messages, and calls blocks/ or plant/; what nodes share is in
common.py (parameters, QoS, diagnostics, the tick join, main) and programs.py (the program
clock, gait_command, the servo parameters); no node imports another.

stability_monitor (the stability margin of eqs. 68-74) observes the measured state; no node
waits for it.
"""

import os as _os
import signal as _signal
import sys as _sys

#: The executables of the nodes (setup.py's console scripts).
EXECUTABLES = ('function_generator', 'load_feedforward', 'joint_servo', 'plant_simulator',
               'transducer_feedback', 'compensator', 'stability_monitor', 'synergy_replanner')


def _quiet_exit(signum, frame):            # pragma: no cover - runs in a child process
    """End a node still importing its modules, without a KeyboardInterrupt traceback."""
    _os._exit(0)


def _starting_a_node() -> bool:
    """Return whether this process is a node executable, still importing (not a test)."""
    arg0 = _sys.argv[0] if _sys.argv else ''
    return arg0 == '-m' or _os.path.basename(arg0) in EXECUTABLES


if _starting_a_node() and _signal.getsignal(_signal.SIGINT) is _signal.default_int_handler:
    # Ctrl-C during the second or so of imports (numpy, MuJoCo, rclpy) ends the process at
    # once; rclpy.init (nodes.common.run_node) installs its own handler afterwards.
    _signal.signal(_signal.SIGINT, _quiet_exit)
