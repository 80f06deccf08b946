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

"""SIGINT and SIGTERM to each node started by hand, at random moments: how many end cleanly.

Clean: the process ends within 15 s with status 0 (or -15, SIGTERM during its imports),
printing no traceback, no error and no [FATAL].  Each try runs on a DDS domain of its own::

    python bench/bench_signals.py --synergy out/synergy/level/synergy.npz --tries 20
"""

import argparse
import os
import random
import signal
import subprocess
import sys
import time

NODES = (('joint_servo', ['-p', 'joint:=l_knee']),
         ('function_generator', ['-p', 'joint:=l_knee']), ('load_feedforward', []),
         ('plant_simulator', []), ('compensator', []), ('transducer_feedback', []))
WORDS = ('Traceback', 'Error', 'FATAL', 'still running')


def one_try(module: str, extra: list, synergy: str, sig: int, delay: float) -> str | None:
    """Start ``module``, send ``sig`` after ``delay`` s; return what was wrong, or None."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(110, 200)))
    p = subprocess.Popen([sys.executable, '-m', f'biped_control.nodes.{module}', '--ros-args',
                          '-p', f'synergy_file:={synergy}'] + extra, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True, env=env)
    time.sleep(delay)
    p.send_signal(sig)
    try:
        out, _ = p.communicate(timeout=15)
    except subprocess.TimeoutExpired:
        p.kill()
        return 'did not end within 15 s'
    bad = [ln for ln in out.splitlines() if any(w in ln for w in WORDS)]
    if bad or p.returncode not in (0, -signal.SIGTERM):
        return f'status {p.returncode}: {bad[:2]}'
    return None


def main() -> int:
    """Run the tries; print each failure and the count of clean ends."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--synergy', required=True)
    ap.add_argument('--tries', type=int, default=20, help='per node and signal')
    ap.add_argument('--max-delay', type=float, default=4.0)
    a = ap.parse_args()
    random.seed(1)
    n = clean = 0
    for module, extra in NODES:
        for sig in (signal.SIGINT, signal.SIGTERM):
            for _ in range(a.tries):
                delay = random.uniform(0.05, a.max_delay)
                why = one_try(module, extra, a.synergy, sig, delay)
                n += 1
                clean += why is None
                if why:
                    print(f'{module} {sig.name} after {delay:.2f} s: {why}', flush=True)
    print(f'{clean} of {n} ended cleanly')
    return 0 if clean == n else 1


if __name__ == '__main__':
    sys.exit(main())
