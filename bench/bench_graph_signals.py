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

"""Benchmark: a signal to the whole walking graph, under the launcher and started by hand.

* ``launcher``: launch_graph in processes mode (config/graph.yaml, walking until stopped);
  SIGINT to the launcher after --wait s.  Clean: exit 130 and no traceback in its output.
* ``hand``: every node of the graph started one by one from config/nodes.yaml (as the
  README's "Node by node" does), the signal to each after --wait s.  Clean: every process
  ends within 15 s with status 0 or 130 (or -2/-15) and prints no traceback and no [FATAL].

Each try runs on a DDS domain of its own, processes found by PID.  Usage:

    python bench/bench_graph_signals.py [--how launcher hand] [--signal SIGINT] [--tries 20]
"""

import argparse
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from biped_control.run.graph_config import load_graph_config, node_plan  # noqa: E402


def launcher_try(domain: int, sig: int, wait: float) -> str | None:
    """Run the launcher (processes mode), signal it; return what was wrong, or None."""
    import yaml
    g = load_graph_config(None)
    g.update(duration=0.0, mode='processes', bag=False, out=tempfile.mkdtemp())
    cfg = Path(tempfile.mkdtemp()) / 'graph.yaml'
    cfg.write_text(yaml.safe_dump({'graph': g}))
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    p = subprocess.Popen([sys.executable, '-m', 'biped_control.run.launch_graph', '--config',
                          str(cfg)], cwd=REPO, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.STDOUT, text=True)
    time.sleep(wait)
    p.send_signal(sig)
    try:
        out, _ = p.communicate(timeout=60)
    except subprocess.TimeoutExpired:
        p.kill()
        return 'the launcher hung'
    if p.returncode not in (130, 0):
        return f'exit {p.returncode}'
    if 'Traceback' in out or 'FATAL' in out:
        return 'traceback'
    return None


def hand_try(domain: int, sig: int, wait: float) -> str | None:
    """Start every node by hand, signal each; return what was wrong, or None."""
    plan = [(mod, name) for mod, _, name, _ in node_plan(load_graph_config(None))]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    procs = []
    for mod, name in plan:
        f = tempfile.TemporaryFile(mode='w+')
        p = subprocess.Popen([sys.executable, '-m', f'biped_control.nodes.{mod}', '--ros-args',
                              '--params-file', 'config/nodes.yaml', '-r', f'__node:={name}'],
                             cwd=REPO, env=env, stdout=f, stderr=subprocess.STDOUT,
                             start_new_session=True)
        procs.append((name, p, f))
    time.sleep(wait)
    for _, p, _ in procs:
        p.send_signal(sig)
    end = time.monotonic() + 15.0
    wrong = []
    for name, p, f in procs:
        try:
            rc = p.wait(timeout=max(0.1, end - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
            wrong.append(f'{name} hung')
            continue
        f.seek(0)
        text = f.read()
        if rc not in (0, 130, -2, -15):
            wrong.append(f'{name} exit {rc}')
        elif 'Traceback' in text or 'FATAL' in text:
            wrong.append(f'{name} traceback')
    return ', '.join(wrong) or None


def main(argv=None) -> int:
    """Run the tries; print one line each and the count."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--how', nargs='+', default=['launcher', 'hand'],
                    choices=['launcher', 'hand'])
    ap.add_argument('--signal', default='SIGINT', choices=['SIGINT', 'SIGTERM'])
    ap.add_argument('--tries', type=int, default=20)
    ap.add_argument('--wait', type=float, default=12.0, help='s between start and signal')
    a = ap.parse_args(argv)
    sig = getattr(signal, a.signal)
    for how in a.how:
        bad = 0
        for k in range(a.tries):
            why = (launcher_try if how == 'launcher' else hand_try)(120 + k % 60, sig, a.wait)
            bad += why is not None
            print(f'{how} {a.signal} try {k + 1}: {why or "clean"}', flush=True)
        print(f'{how} {a.signal}: {a.tries - bad} of {a.tries} clean', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
