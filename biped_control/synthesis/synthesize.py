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

"""``synthesize_gait``: compute the nominal synergy of a gait and write it with its plots.

Python API: :func:`synthesize_gait` (one gait), :func:`largest_plausible_S` (Fig. 7's T = 2 s
case), :func:`st_map` (the analogue of Fig. 10).  Command line: ``ros2 run biped_control
synthesize_gait --help`` (or ``python -m biped_control.synthesis.synthesize``).  With
``--library`` it also synthesizes the synergy library of the replanner (eqs. 45-67:
:func:`biped_control.synthesis.replanning.build_library` over an (S, T) grid, into
``<out>/library/`` with its ``index.json``) and prints its coverage (:func:`coverage_report`).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time

import numpy as np

from .gait import GAIT_KINDS, load_gait, make_program
from ..plant.model import BipedModel, COORDS
from ..params import ConfigError, load_params
from .synergy import SolverOptions, Synergy, SynthesisError, synthesize

_PSI, _THETA = COORDS.index('trunk_pitch'), COORDS.index('frontal')


def summary(syn: Synergy, bm: BipedModel | None = None) -> dict:
    """Return the JSON summary of a synergy (what the README and docs quote).

    With the biped ``bm`` it also gives ``single_support`` (the shares of the program's
    single support with the anchor flat and with the transducer method valid:
    :func:`biped_control.blocks.transducer.planned_validity`).
    """
    from ..run import plots         # matplotlib: not imported by the command line's error paths
    m = dict(syn.meta)
    if bm is not None:
        from ..blocks.transducer import planned_validity
        m['single_support'] = planned_validity(syn, bm)
    m['psi_range_deg'] = [math.degrees(float(syn.phi[:, _PSI].min())),
                          math.degrees(float(syn.phi[:, _PSI].max()))]
    m['theta_range_deg'] = [math.degrees(float(syn.phi[:, _THETA].min())),
                            math.degrees(float(syn.phi[:, _THETA].max()))]
    m['psi_amp_deg'] = plots.amplitude(syn.phi[:, _PSI])
    m['theta_amp_deg'] = plots.amplitude(syn.phi[:, _THETA])
    m['joint_range_deg'] = {c: [math.degrees(float(syn.phi[:, k].min())),
                                math.degrees(float(syn.phi[:, k].max()))]
                            for k, c in enumerate(COORDS)}
    m['peak_load_Nm'] = {c: float(np.max(np.abs(syn.loads[:, k]))) for k, c in enumerate(COORDS)}
    return m


def synthesize_gait(bm: BipedModel, gait: str = 'level', S: float = 1.0,
                    T: float | None = None, gait_file: str | None = None,
                    opts: SolverOptions | None = None, y0=None,
                    require_plausible: bool = True, quick: bool = False) -> tuple:
    """Synthesize one gait; return (Synergy, program).  Raise SynthesisError.

    With ``require_plausible=False`` a periodic solution that breaks a plausibility bound
    (synergy.PLAUSIBLE) is returned anyway, the broken bounds in ``meta['implausible_because']``.
    ``quick``: 100 samples per half period and no playback check (the (S, T) map's points).
    """
    spec = load_gait(gait, gait_file)
    try:
        prog = make_program(bm, spec, S=S, T=T)
    except ValueError as exc:
        raise SynthesisError(f'no plausible periodic solution for {gait} S = {S:g}, T = '
                             f'{T if T is not None else spec.period:g} s: {exc}') from None
    try:
        syn, _ = synthesize(bm, prog, opts, y0=y0, samples_per_half=100 if quick else 500,
                            playback=not quick)
    except (SynthesisError, ValueError) as exc:   # ValueError: e.g. no ZMP (feet would pull)
        raise SynthesisError(f'no plausible periodic solution for {gait} S = {S:g}, '
                             f'T = {prog.T:g} s: {exc}') from None
    if require_plausible and not syn.meta['plausible']:
        raise SynthesisError(
            f'no plausible periodic solution for {gait} S = {S:g}, T = {prog.T:g} s: '
            + '; '.join(syn.meta['implausible_because']))
    return syn, prog


def write_outputs(syn: Synergy, prog, bm: BipedModel, folder: Path,
                  make_plots: bool = True) -> dict:
    """Write synergy.npz, summary.json and the plots into ``folder``; return the summary."""
    folder.mkdir(parents=True, exist_ok=True)
    syn.save(folder / 'synergy.npz')
    s = summary(syn, bm)
    (folder / 'summary.json').write_text(json.dumps(s, indent=2))
    if make_plots:
        from ..run import plots
        plots.phase_plane(syn, folder / 'phase_plane.png')
        plots.zmp_path(syn, bm, folder / 'zmp_path.png')
        plots.zmp_on_foot(syn, bm, folder / 'zmp_on_foot.png')
        plots.joint_programs(syn, prog, folder / 'joints.png')
    return s


def fig7_case(bm: BipedModel, gait: str = 'level', S: float = 1.0, T: float = 2.0,
              gait_file: str | None = None, steps: int = 4, log=None,
              y0: np.ndarray | None = None) -> tuple:
    """Return (Synergy, program) of Fig. 7's case, S = 1 and T = 2 s, by continuation in T.

    The repeatability solver starts from the solution at the gait's own period T0 and follows
    it in ``steps`` steps of T to the requested one (from rest, the unstable upper body of the
    slow gait diverges before the gradient method can act).  ``y0``: the initial state Y0 of
    an already known solution at (S, T0); the continuation then starts from it instead of
    solving T0 again.  The solution is returned even if it breaks a plausibility bound
    (recorded in ``meta['implausible_because']``); it raises SynthesisError if no periodic
    solution is found.
    """
    spec = load_gait(gait, gait_file)
    Ts = np.linspace(spec.period, T, steps + 1)
    if y0 is not None:
        Ts = Ts[1:]
    for k, Tk in enumerate(Ts):
        syn, prog = synthesize_gait(bm, gait, S, float(Tk), gait_file, y0=y0,
                                    require_plausible=False, quick=k < len(Ts) - 1)
        y0 = syn.meta['Y0']
        if log:
            log(f'  fig7 continuation: S = {S:g}, T = {Tk:.3f} s, '
                f'J = {syn.meta["solver"]["J"]:.1e}')
    return syn, prog


def largest_plausible_S(bm: BipedModel, T: float = 2.0, gait: str = 'level',
                        lo: float = 0.2, hi: float = 1.6, tol: float = 0.02,
                        gait_file: str | None = None, log=None) -> tuple:
    """Return (S, Synergy, program) for the largest S at period T with a plausible solution.

    Bisection between ``lo`` (must be plausible) and ``hi``; the reason ``hi`` fails is kept in
    the summary.  Raises SynthesisError if even ``lo`` has no plausible periodic solution.
    """
    best = None
    try:
        best = (lo, *synthesize_gait(bm, gait, lo, T, gait_file))
    except SynthesisError as exc:
        raise SynthesisError(f'no plausible periodic solution at T = {T} s even for S = {lo}: '
                             f'{exc}') from None
    why = None
    try:
        best = (hi, *synthesize_gait(bm, gait, hi, T, gait_file))
        return best + (None,)
    except SynthesisError as exc:
        why = str(exc)
    a, b = lo, hi
    while b - a > tol:
        mid = 0.5 * (a + b)
        try:
            best = (mid, *synthesize_gait(bm, gait, mid, T, gait_file, y0=best[1].meta['Y0']))
            a = mid
        except SynthesisError as exc:
            b, why = mid, str(exc)
        if log:
            log(f'  fig7 bisection: S in [{a:.3f}, {b:.3f}]')
    return best + (why,)


def st_map(bm: BipedModel, S_values, T_values, gait: str = 'level',
           gait_file: str | None = None, log=None, y0=None) -> list:
    """Solve over a grid of (S, T); return one record per point (the analogue of Fig. 10).

    Continuation: the T values are taken in order and, for each, the S values outward from
    the one nearest to 1, each solve starting from its neighbour's solution (the first from
    the nearest S of the previous T; the very first from ``y0``, the Y0 of the gait's nominal
    synergy when known, else from rest).
    """
    out = []
    S_values = [float(x) for x in S_values]
    centre = int(np.argmin([abs(x - 1.0) for x in S_values]))
    order = [centre] + [i for k in range(1, len(S_values))
                        for i in (centre - k, centre + k) if 0 <= i < len(S_values)]
    y_row = y0
    for T in T_values:
        found = {}
        for i in order:
            S = S_values[i]
            near = [j for j in (i - 1, i + 1) if j in found]
            y0 = found[near[0]] if near else y_row
            t0 = time.perf_counter()
            rec = {'S': S, 'T': float(T)}
            try:
                syn, _ = synthesize_gait(bm, gait, S, T, gait_file, y0=y0, quick=True)
                found[i] = syn.meta['Y0']
                s = summary(syn)
                rec.update(plausible=True, J=s['solver']['J'], psi_amp_deg=s['psi_amp_deg'],
                           theta_amp_deg=s['theta_amp_deg'], psi_range_deg=s['psi_range_deg'],
                           theta_range_deg=s['theta_range_deg'])
            except SynthesisError as exc:
                rec.update(plausible=False, reason=str(exc))
            rec['seconds'] = time.perf_counter() - t0
            out.append(rec)
            if log:
                log(f"  map S = {S:.2f} T = {T:.2f}: "
                    + ('plausible' if rec['plausible'] else 'none: ' + rec['reason'][:80]))
        if centre in found:
            y_row = found[centre]
    out.sort(key=lambda r: (r['T'], r['S']))
    return out


def coverage_report(cov) -> list:
    """Return the lines that describe a library's coverage (a ``replanning.Coverage``)."""
    n = len(cov.S_values) * len(cov.T_values)
    lines = [f'library coverage: {len(cov.available)} of {n} grid points plausible; '
             f'S {cov.S_range[0]:g}..{cov.S_range[1]:g}, T {cov.T_range[0]:g}..'
             f'{cov.T_range[1]:g} s',
             '  S grid: ' + ', '.join(f'{x:g}' for x in cov.S_values),
             '  T grid: ' + ', '.join(f'{x:g}' for x in cov.T_values) + ' s']
    lines += [f'  missing S = {S:g}, T = {T:g}: {why[:100]}' for S, T, why in cov.missing]
    lines += [f'  implausible S = {S:g}, T = {T:g}: {why[:100]}' for S, T, why in cov.implausible]
    return lines


def coverage_summary(cov) -> dict:
    """Return a library's coverage as JSON-able numbers (index.json's ``library`` entry)."""
    return {'S_values': list(cov.S_values), 'T_values': list(cov.T_values),
            'available': [list(p) for p in cov.available],
            'S_range': list(cov.S_range), 'T_range': list(cov.T_range),
            'missing': [[S, T, why] for S, T, why in cov.missing],
            'implausible': [[S, T, why] for S, T, why in cov.implausible]}


def _range(text: str) -> list:
    try:
        a, b, n = text.split(':')
        return [round(float(x), 6) for x in np.linspace(float(a), float(b), int(n))]
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected LO:HI:N, got {text!r}') from None


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    p = argparse.ArgumentParser(
        prog='synthesize_gait',
        description='Synthesize the nominal synergy of a biped gait (Vukobratovic & Stepanenko '
                    '1972, eqs. 1-18) and write synergy.npz, summary.json and plots.')
    p.add_argument('--gait', default='all', choices=GAIT_KINDS + ('all', 'none'),
                   help='gait type of Fig. 4 (default: all three; none: only --fig7, --map, '
                        '--library)')
    p.add_argument('-S', type=float, default=1.0, help='step-length parameter S of eq. 46')
    p.add_argument('-T', type=float, default=None, help='period T in s (default: the natural T0)')
    p.add_argument('--out', type=Path, default=Path('out/synergy'), help='output folder')
    p.add_argument('--biped', default=None,
                   help='biped parameter file (default config/biped.yaml)')
    p.add_argument('--gaits', default=None, help='gait file (default config/gait.yaml)')
    p.add_argument('--fig7', action='store_true',
                   help="also solve Fig. 7's case: S = 1, T = 2 s (by continuation in T)")
    p.add_argument('--map', action='store_true', help='also compute the (S, T) map (Fig. 10)')
    p.add_argument('--map-S', type=_range, default=_range('0.6:1.4:5'), metavar='LO:HI:N',
                   help='S values of the map (default 0.6:1.4:5)')
    p.add_argument('--map-T', type=_range, default=_range('0.7:2.0:4'), metavar='LO:HI:N',
                   help='T values of the map in s (default 0.7:2.0:4)')
    p.add_argument('--library', action='store_true',
                   help='also synthesize the synergy library of synergy_replanner over the '
                        '--library-S x --library-T grid into <out>/library/ (index.json) and '
                        'print its coverage')
    p.add_argument('--library-gait', default='level', choices=GAIT_KINDS,
                   help='gait of the library (default level)')
    p.add_argument('--library-S', type=_range, default=_range('0.8:1.2:5'), metavar='LO:HI:N',
                   help='S values of the library (default 0.8:1.2:5)')
    p.add_argument('--library-T', type=_range, default=None, metavar='LO:HI:N',
                   help="T values of the library in s (default: the gait's T0 times 0.9, 1 "
                        'and 1.1)')
    p.add_argument('--full', action='store_true',
                   help='library at full resolution (500 samples per half period and the '
                        'playback check) instead of quick (100, no check)')
    p.add_argument('--no-plots', action='store_true', help='write no PNG files')
    p.add_argument('-q', '--quiet', action='store_true', help='print only errors')
    return p


def main(argv=None) -> int:
    """Run the command line; return the exit status (0 ok, 1 no solution, 2 bad input)."""
    args = build_parser().parse_args(argv)
    log = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    try:
        bm = BipedModel(load_params(args.biped))
        kinds = {'all': GAIT_KINDS, 'none': ()}.get(args.gait, (args.gait,))
        for k in kinds + ((args.library_gait,) if args.library else ()):
            load_gait(k, args.gaits)       # validate every requested gait before solving
    except ConfigError as exc:
        print(f'synthesize_gait: error: {exc}', file=sys.stderr)
        return 2
    status = 0
    index = {}
    starts = {}                     # the Y0 of each gait solved here: the map's, the library's
    for k in kinds:
        t0 = time.perf_counter()
        try:
            syn, prog = synthesize_gait(bm, k, args.S, args.T, args.gaits)
        except SynthesisError as exc:
            print(f'synthesize_gait: {exc}', file=sys.stderr)
            index[k] = {'error': str(exc)}
            status = 1
            continue
        starts[k] = syn.meta['Y0']
        s = write_outputs(syn, prog, bm, args.out / k, not args.no_plots)
        index[k] = {'folder': str(args.out / k), 'S': s['S'], 'T': s['T'], 'J': s['solver']['J']}
        log(f"{k}: S = {s['S']:.2f}, T = {s['T']:.2f} s, J = {s['solver']['J']:.2e} "
            f"({s['solver']['gradient_iterations']} gradient + "
            f"{s['solver']['newton_iterations']} Newton iterations), ZMP error "
            f"{s['zmp_error_max_m'] * 1e3:.2e} mm, psi {s['psi_range_deg'][0]:.1f}..."
            f"{s['psi_range_deg'][1]:.1f} deg, theta {s['theta_range_deg'][0]:.1f}..."
            f"{s['theta_range_deg'][1]:.1f} deg [{time.perf_counter() - t0:.0f} s] "
            f"-> {args.out / k}")
    if args.fig7:
        try:
            syn, prog = fig7_case(bm, 'level', gait_file=args.gaits, log=log)
            s = write_outputs(syn, prog, bm, args.out / 'fig7', not args.no_plots)
            index['fig7'] = {'S': s['S'], 'T': s['T'], 'J': s['solver']['J'],
                             'implausible_because': s['implausible_because']}
            log(f"fig7: S = {s['S']:g}, T = {s['T']:g} s, J = {s['solver']['J']:.1e}, psi "
                f"amplitude {s['psi_amp_deg']:.1f} deg, theta {s['theta_amp_deg']:.1f} deg"
                + (f" ({'; '.join(s['implausible_because'])})"
                   if s['implausible_because'] else ''))
        except SynthesisError as exc:
            print(f'synthesize_gait: fig7: {exc}', file=sys.stderr)
            status = 1
    if args.map:
        recs = st_map(bm, args.map_S, args.map_T, 'level', args.gaits, log, starts.get('level'))
        (args.out / 'map').mkdir(parents=True, exist_ok=True)
        (args.out / 'map' / 'map.json').write_text(json.dumps(recs, indent=2))
        if not args.no_plots:
            from ..run import plots
            plots.st_map(recs, args.out / 'map' / 'st_map.png', 'level')
        index['map'] = {'points': len(recs), 'plausible': sum(r['plausible'] for r in recs)}
    if args.library:
        from .replanning import build_library
        T_values = args.library_T
        if T_values is None:
            T0 = load_gait(args.library_gait, args.gaits).period
            T_values = [round(T0 * f, 6) for f in (0.9, 1.0, 1.1)]
        folder = args.out / 'library'
        t0 = time.perf_counter()
        lib = build_library(bm, args.library_S, T_values, folder, args.library_gait,
                            args.gaits, quick=not args.full, log=log,
                            y0=starts.get(args.library_gait))
        try:
            cov = lib.coverage()
        except ValueError as exc:          # no plausible synergy at any grid point
            print(f'synthesize_gait: library: {exc}', file=sys.stderr)
            index['library'] = {'folder': str(folder), 'error': str(exc)}
            status = 1
        else:
            for line in coverage_report(cov):
                print(line, flush=True)
            log(f'library: {folder / "index.json"} [{time.perf_counter() - t0:.0f} s]')
            index['library'] = {'folder': str(folder), 'index': str(folder / 'index.json'),
                                'gait': args.library_gait, **coverage_summary(cov)}
    args.out.mkdir(parents=True, exist_ok=True)
    top = args.out / 'index.json'
    if not kinds:
        # no gait synthesized: add to an existing index, and write none of our own (an index
        # is what `bash .ci/main` takes for "the gaits are synthesized")
        if not top.exists():
            return status
        try:
            index = {**json.loads(top.read_text()), **index}
        except ValueError:
            pass
    top.write_text(json.dumps(index, indent=2))
    return status


if __name__ == '__main__':
    sys.exit(main())
