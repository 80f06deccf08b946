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

"""The run folder of launch_graph: its name, summary.json, and the figures of the recorded run.

:func:`summarize` reads the bag back (biped_control.run.recording) and adds the tracking error,
the ZMP figures by measured contact and the pictures to the run's result;
:func:`write_summary` writes ``summary.json`` whatever the end of the run.
"""

from __future__ import annotations

import json
from pathlib import Path
import time

import numpy as np

from ..names import COORDS
from ..params import ConfigError
from ..synergy_file import Synergy


def reference_program(cfg: dict):
    """Return the program the run should have followed: the synergy, or its schedule.

    With a gait change the schedule switches at the step boundary after the command's stamp,
    as every generator does (biped_control.blocks.schedule.GaitSchedule.request).
    """
    syn = Synergy.load(cfg['synergy_file'])
    gc = cfg.get('gait_change')
    if not gc:
        return syn
    from ..blocks.schedule import GaitSchedule
    sch = GaitSchedule(syn, 0.0)
    new = [s for s in (Synergy.load(p) for p in cfg['synergy_library'])
           if abs(s.meta['S'] - gc['S']) < 1e-6 and abs(s.meta['T'] - gc['T']) < 1e-6]
    if new:
        sch.request(gc['t'], new[0])
    return sch


def summarize(cfg: dict, res: dict, bag: Path, out: Path) -> dict:
    """Add the tracking error and the ZMP figures of the recorded run to ``res``; plot them.

    The tracking error is against the program the run followed (with a gait change, the
    schedule of reference_program); the ZMP figures and plots place the law of the base
    synergy (graph.synergy_file), phase by phase.
    """
    from ..plant.model import BipedModel
    from .recording import (measured_zmp, read_run, run_plots, tracking, zmp_plot,
                            zmp_tracking)
    ref = reference_program(cfg)
    run = read_run(bag)
    if len(run['margin']):
        res['stability_margin'] = margin_summary(run['margin'])
    if len(run['t']):
        res['rms_joint_error_deg'] = dict(zip(COORDS, tracking(run, ref)['rms_deg'].tolist()))
        base = Synergy.load(cfg['synergy_file'])
        run_plots(run, base, out)
        bm = BipedModel()
        zmp_plot(run, base, bm, out)
        from .video import pictures
        res.update(pictures(run, bm, bag, out))  # walk.gif, the biped as markers in the bag
        z = measured_zmp(run, bm)
        res['ticks_with_a_foot_on_an_edge'] = float(np.mean(
            [not (lo[:3].all() or lo[3:].all()) for lo in z['loaded']]))
        zt = zmp_tracking(run, base, bm)
        res['zmp_error_single_support_m'] = {k: zt[k] for k in ('median', 'p95')}
        res['ticks_without_ground_force'] = zt['ticks_without_support']
        res['transducer_valid_in_single_support'] = zt['transducer_valid']
    return res


def margin_summary(margin: np.ndarray) -> dict:
    """Return the figures of the recorded stability margin (N, 3: frontal, sagittal, smaller).

    Over every tick, the smaller margin (1 where the one-foot model does not apply,
    biped_control.blocks.margin): the smallest, 5th percentile and median, and the shares of
    ticks below the coefficient of Fig. 14 and below 0 (outside the region of eqs. 72-74).
    Per plane the same over the ticks where its model applies (a margin other than exactly 1).
    """
    from ..blocks.margin import COEFFICIENT
    m = np.asarray(margin, dtype=float)

    def figures(z):
        if not len(z):
            return {'ticks': 0}
        return {'ticks': int(len(z)), 'min': float(np.min(z)), 'p5': float(np.percentile(z, 5)),
                'median': float(np.median(z)),
                'below_coefficient': float(np.mean(z < COEFFICIENT)),
                'outside': float(np.mean(z < 0.0))}
    out = {'coefficient': COEFFICIENT, **figures(m[:, 2])}
    for j, plane in enumerate(('frontal', 'sagittal')):
        out[plane] = figures(m[m[:, j] != 1.0, j])
    return out


def run_folder(out: str) -> Path:
    """Make and return a new run folder ``out/<time>`` (``-2``, ``-3`` ... when it exists)."""
    base = Path(out)
    if base.exists() and not base.is_dir():
        raise ConfigError(f'graph.out: {base} exists and is not a directory')
    stamp = time.strftime('%Y%m%d-%H%M%S')
    for k in range(1, 1000):
        folder = base / (stamp if k == 1 else f'{stamp}-{k}')
        try:
            folder.mkdir(parents=True)
            return folder
        except FileExistsError:
            continue
        except OSError as exc:
            raise ConfigError(f'graph.out: cannot make {folder}: {exc.strerror}') from None
    raise ConfigError(f'graph.out: no free run folder name in {base}')  # pragma: no cover


def write_summary(out: Path, res: dict) -> None:
    """Write ``summary.json`` (every run, whatever its end: ``status`` and ``reason``)."""
    (out / 'summary.json').write_text(json.dumps(res, indent=2, default=_json_default))


def _json_default(v):
    try:
        return float(v)
    except (TypeError, ValueError):
        return str(v)
