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

"""Benchmark: what the recorder's serializer costs a tick of the composed Fig. 18 graph.

In composed mode the recorder gets the per-tick messages as objects and serializes them for
the bag (nodes.recorder, nodes.cdr.cdr_bytes).  The default graph of config/graph.yaml
(lock-step, the recorder on) walks ``--seconds`` once with each serializer, alternately
``--repeat`` times: nodes.cdr's own writer (``cdr_bytes``) and rclpy's ``serialize_message``
cut to the exact length (``rclpy_cdr_bytes``, what cdr_bytes was before).  Reported per
tick: the serializer's time (the six recorded messages), the bag writer's, and the process's
CPU time over the run.  Usage (from the repository root, after `source .ci/env.sh`):

    python bench/bench_recorder.py [--synergy out/synergy/level/synergy.npz] [--seconds 6]
        [--repeat 2] [--out docs/bench/recorder.md]
"""

import argparse
import os
from pathlib import Path
import sys
import tempfile
import time

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from biped_control.nodes import cdr, recorder  # noqa: E402
from biped_control.run import recording  # noqa: E402
from biped_control.run.graph_config import load_graph_config  # noqa: E402
from biped_control.run.launch_graph import run_composed  # noqa: E402


def run_once(synergy: str, seconds: float, serializer) -> dict:
    """Walk the default graph ``seconds`` with ``serializer`` as the recorder's; return times."""
    spent = {'serialize': 0.0, 'write': 0.0}
    write = recording.BagWriter.write

    def timed_serializer(msg):
        t = time.perf_counter()
        data = serializer(msg)
        spent['serialize'] += time.perf_counter() - t
        return data

    def timed_write(self, *a):
        t = time.perf_counter()
        write(self, *a)
        spent['write'] += time.perf_counter() - t

    recorder.cdr_bytes, recording.BagWriter.write = timed_serializer, timed_write
    try:
        with tempfile.TemporaryDirectory() as tmp:
            cfg = load_graph_config(None)
            cfg.update(synergy_file=synergy, out=tmp, duration=seconds)
            c0 = time.process_time()
            res = run_composed(cfg, log=lambda *a: None, bag_path=Path(tmp) / 'bag')
            cpu = time.process_time() - c0
    finally:
        recorder.cdr_bytes, recording.BagWriter.write = cdr.cdr_bytes, write
    n = max(1, res['ticks'])
    return {'ticks': res['ticks'], 'fallen': res['fallen'],
            'serialize_us': 1e6 * spent['serialize'] / n, 'write_us': 1e6 * spent['write'] / n,
            'cpu_us': 1e6 * cpu / n}


def main() -> None:
    """Run the benchmark; write the table."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--synergy', default='out/synergy/level/synergy.npz')
    ap.add_argument('--seconds', type=float, default=6.0)
    ap.add_argument('--repeat', type=int, default=2)
    ap.add_argument('--out', default='docs/bench/recorder.md')
    a = ap.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rows = {'cdr_bytes (nodes.cdr writer)': cdr.cdr_bytes,
            'rclpy serialize_message, cut': cdr.rclpy_cdr_bytes}
    out = {k: [] for k in rows}
    for _ in range(a.repeat):
        for name, f in rows.items():
            r = run_once(a.synergy, a.seconds, f)
            out[name].append(r)
            print(name, r, flush=True)
    lines = [
        '# The recorder\'s serializer in the composed graph',
        '',
        f'`python bench/bench_recorder.py --seconds {a.seconds:g} --repeat {a.repeat}`: the '
        'default graph of config/graph.yaml (lock-step, 500 Hz, transducer block, compensator, '
        f'recorder), {a.seconds:g} s per run, the two serializers alternately. Per tick (the '
        'recorder\'s six messages), the minimum over the runs; CPU is the whole process\'s over '
        'the run, start-up included.',
        '',
        '| serializer | serialize, us/tick | bag writer, us/tick | process CPU, us/tick |',
        '|---|---|---|---|']
    for name, rs in out.items():
        lines.append(f'| {name} | {min(r["serialize_us"] for r in rs):.0f} | '
                     f'{min(r["write_us"] for r in rs):.0f} | '
                     f'{min(r["cpu_us"] for r in rs):.0f} |')
    Path(a.out).write_text('\n'.join(lines) + '\n')
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
