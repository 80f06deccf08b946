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

"""Load and validate the biped parameter file (config/biped.yaml).

The file is the single description of the mechanism of Fig. 3 of the paper.  Every error names
the offending key (``segments.thigh.mass_pct``) so that a malformed file fails at load with a
message a user can act on, never with a bare traceback.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml


class ConfigError(ValueError):
    """A parameter file is missing a key, has a wrong type or an out-of-range value."""


def package_share() -> Path:
    """Return the folder that holds config/ (source tree or colcon install share)."""
    here = Path(__file__).resolve().parent
    for cand in (here.parent, here / 'share'):
        if (cand / 'config' / 'biped.yaml').is_file():
            return cand
    try:  # installed by colcon: share/biped_control/config
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory('biped_control'))
    except Exception:  # noqa: BLE001 - any failure means "not found"
        pass
    env = os.environ.get('BIPED_CONTROL_SHARE')
    if env:
        return Path(env)
    raise ConfigError('cannot find config/biped.yaml: '
                      'set BIPED_CONTROL_SHARE to the package share')


def default_config_path(name: str = 'biped.yaml') -> Path:
    """Return the path of a file in the package's config/ folder."""
    return package_share() / 'config' / name


def load_yaml(path: str | os.PathLike) -> dict:
    """Read a YAML mapping, turning I/O and syntax problems into ConfigError."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(f'{p}: cannot read file: {exc.strerror}') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f'{p}: not valid YAML: {exc}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{p}: top level must be a mapping, got {type(data).__name__}')
    return data


def get(d: Mapping, key: str, path: str, kind: str = 'float', *, lo: float | None = None,
        hi: float | None = None, lo_open: bool = False, default: Any = ...) -> Any:
    """Fetch ``d[key]`` checking type and range; ``path`` names the key in errors."""
    full = f'{path}.{key}' if path and not key.startswith('[') else f'{path}{key}'
    if not isinstance(d, Mapping):
        raise ConfigError(f'{path}: must be a mapping')
    if key not in d:
        if default is not ...:
            return default
        raise ConfigError(f'{full}: missing key')
    v = d[key]
    if kind == 'float':
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f'{full}: must be a number, got {type(v).__name__} {v!r}')
        v = float(v)
        if not math.isfinite(v):
            raise ConfigError(f'{full}: must be finite, got {v}')
        if lo is not None and (v < lo or (lo_open and v == lo)):
            raise ConfigError(f'{full}: must be {">" if lo_open else ">="} {lo}, got {v}')
        if hi is not None and v > hi:
            raise ConfigError(f'{full}: must be <= {hi}, got {v}')
    elif kind == 'int':
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f'{full}: must be an integer, got {type(v).__name__} {v!r}')
        if lo is not None and v < lo:
            raise ConfigError(f'{full}: must be >= {lo}, got {v}')
        if hi is not None and v > hi:
            raise ConfigError(f'{full}: must be <= {hi}, got {v}')
    elif kind == 'str':
        if not isinstance(v, str):
            raise ConfigError(f'{full}: must be a string, got {type(v).__name__} {v!r}')
    elif kind == 'bool':
        if not isinstance(v, bool):
            raise ConfigError(f'{full}: must be true or false, got {v!r}')
    elif kind == 'map':
        if not isinstance(v, Mapping):
            raise ConfigError(f'{full}: must be a mapping, got {type(v).__name__}')
    elif kind == 'list':
        if not isinstance(v, (list, tuple)):
            raise ConfigError(f'{full}: must be a list, got {type(v).__name__}')
    else:  # pragma: no cover - programming error
        raise ValueError(kind)
    return v


#: MuJoCo's friction cones (``option/cone``), the first the default of config/biped.yaml
FRICTION_CONES = ('elliptic', 'pyramidal')


def _choice(d: Mapping, key: str, path: str, choices: tuple) -> str:
    """Fetch a string ``d[key]`` that must be one of ``choices``."""
    v = get(d, key, path, 'str')
    if v not in choices:
        raise ConfigError(f'{path}.{key}: must be one of {", ".join(choices)}, got {v!r}')
    return v


def get_vec(d: Mapping, key: str, path: str, n: int, *, lo: float | None = None,
            hi: float | None = None) -> np.ndarray:
    """Fetch a list of ``n`` finite numbers."""
    v = get(d, key, path, 'list')
    full = f'{path}.{key}'
    if len(v) != n:
        raise ConfigError(f'{full}: must have {n} entries, got {len(v)}')
    out = [get({f'[{i}]': x}, f'[{i}]', full, 'float', lo=lo, hi=hi) for i, x in enumerate(v)]
    arr = np.asarray(out, dtype=float)
    return arr


@dataclass(frozen=True)
class Segment:
    """One rigid segment: mass, length, centre of mass and principal inertia."""

    name: str
    mass: float            #: kg
    length: float          #: m, origin -> other end
    cm_from_origin: float  #: m, along the segment from its ORIGIN endpoint
    inertia: np.ndarray    #: kg m^2 about the CM: (about x, about y, about z) in the body frame


@dataclass(frozen=True)
class Transducers:
    """The three vertical force transducers of Fig. 9, relative to the nominal point N."""

    n_ahead_of_ankle: float
    d1: float
    d2: float
    s: float
    radius: float

    def points(self) -> np.ndarray:
        """Return A, B, C as rows (x, y) relative to N."""
        return np.array([[-self.d1, 0.0], [self.d2, self.s], [self.d2, -self.s]])


@dataclass(frozen=True)
class BipedParams:
    """Validated parameters of the biped (Fig. 3) and its feet (Fig. 9)."""

    source: str
    body_mass: float
    height: float
    segments: dict
    ankle_height: float
    foot_length: float
    foot_width: float
    heel_behind_ankle: float
    hip_width: float
    neck_length: float
    shoulder_width: float
    shoulder_below_supr: float
    elbow_flexion: float
    transducers: Transducers
    joint_ranges: dict     #: name -> (lo, hi) radians
    friction: float
    torsional_friction: float
    cone: str              #: MuJoCo friction cone, 'elliptic' or 'pyramidal'
    impratio: float        #: frictional-to-normal constraint impedance (elliptic cones)
    solref: tuple
    solimp: tuple
    timestep: float
    gravity: float

    @property
    def thigh(self) -> Segment:
        """Return the thigh segment."""
        return self.segments['thigh']

    @property
    def shank(self) -> Segment:
        """Return the shank segment."""
        return self.segments['shank']

    @property
    def leg_length(self) -> float:
        """Hip joint to ankle joint, fully extended."""
        return self.thigh.length + self.shank.length


_SEGMENTS = ('foot', 'shank', 'thigh', 'pelvis', 'middle_trunk', 'upper_trunk', 'head',
             'upper_arm', 'forearm', 'hand')
_JOINTS = ('hip_pitch', 'knee', 'ankle_pitch', 'trunk_pitch', 'frontal')


def _segment(name: str, d: Mapping, body_mass: float, scale: float) -> Segment:
    path = f'segments.{name}'
    mass_pct = get(d, 'mass_pct', path, lo=0.0, hi=100.0, lo_open=True)
    length = get(d, 'length_mm', path, lo=0.0, lo_open=True) * 1e-3 * scale
    cm = get(d, 'cm_pct', path, lo=0.0, hi=100.0) / 100.0 * length
    r = get_vec(d, 'r_pct', path, 3, lo=0.0) / 100.0 * length
    m = mass_pct / 100.0 * body_mass
    # r = (sagittal: about y, transverse: about x, longitudinal: about the long axis z)
    inertia = m * np.array([r[1] ** 2, r[0] ** 2, r[2] ** 2])
    return Segment(name, m, length, cm, inertia)


def parse_params(data: Mapping, source: str = '<dict>') -> BipedParams:
    """Validate a parsed parameter mapping and derive the segment properties."""
    body = get(data, 'body', '', 'map')
    body_mass = get(body, 'mass', 'body', lo=0.0, lo_open=True)
    height = get(body, 'height', 'body', lo=0.5, hi=3.0)
    ref_h = get(body, 'reference_height', 'body', lo=0.5, hi=3.0)
    scale = height / ref_h
    segs_in = get(data, 'segments', '', 'map')
    segs = {n: _segment(n, get(segs_in, n, 'segments', 'map'), body_mass, scale)
            for n in _SEGMENTS}
    total = sum(s.mass for n, s in segs.items()) + sum(
        segs[n].mass for n in ('foot', 'shank', 'thigh', 'upper_arm', 'forearm', 'hand'))
    if abs(total - body_mass) > 0.02 * body_mass:
        raise ConfigError(f'segments: mass_pct values (paired segments counted twice) sum to '
                          f'{100 * total / body_mass:.2f} %, not 100 % (within 2 %)')
    geo = get(data, 'geometry', '', 'map')
    ankle_h = get(geo, 'ankle_height_frac', 'geometry', lo=0.0, hi=0.2, lo_open=True) * height
    foot_w = get(geo, 'foot_width_frac', 'geometry', lo=0.0, hi=0.2, lo_open=True) * height
    heel = get(geo, 'heel_behind_ankle', 'geometry', lo=0.0, hi=1.0)
    hip_w = get(geo, 'hip_width', 'geometry', lo=0.0, hi=1.0, lo_open=True)
    neck = get(geo, 'neck_length', 'geometry', lo=0.0, hi=0.5)
    sh_w = get(geo, 'shoulder_width', 'geometry', lo=0.0, hi=1.5, lo_open=True)
    sh_b = get(geo, 'shoulder_below_supr', 'geometry', lo=0.0, hi=0.5)
    elbow = math.radians(get(geo, 'elbow_flexion_deg', 'geometry', lo=0.0, hi=150.0))
    tr = get(data, 'transducers', '', 'map')
    foot_len = segs['foot'].length
    td = Transducers(
        n_ahead_of_ankle=get(tr, 'n_ahead_of_ankle', 'transducers', lo=-foot_len, hi=foot_len),
        d1=get(tr, 'd1', 'transducers', lo=0.0, lo_open=True, hi=foot_len),
        d2=get(tr, 'd2', 'transducers', lo=0.0, lo_open=True, hi=foot_len),
        s=get(tr, 's', 'transducers', lo=0.0, lo_open=True, hi=foot_w),
        radius=get(tr, 'radius', 'transducers', lo=0.0, lo_open=True, hi=0.05))
    heel_x = -heel * foot_len
    toe_x = heel_x + foot_len
    if td.n_ahead_of_ankle - td.d1 < heel_x - 1e-9:
        raise ConfigError('transducers.d1: A lies behind the heel')
    if td.n_ahead_of_ankle + td.d2 > toe_x + 1e-9:
        raise ConfigError('transducers.d2: B and C lie in front of the toes')
    jin = get(data, 'joints', '', 'map')
    ranges = {}
    for n in _JOINTS:
        lo_hi = get_vec(get(jin, n, 'joints', 'map'), 'range', f'joints.{n}', 2)
        if not lo_hi[0] < lo_hi[1]:
            raise ConfigError(f'joints.{n}.range: lower bound must be below upper bound')
        ranges[n] = tuple(np.radians(lo_hi))
    con = get(data, 'contact', '', 'map')
    sim = get(data, 'simulation', '', 'map')
    return BipedParams(
        source=source, body_mass=body_mass, height=height, segments=segs,
        ankle_height=ankle_h, foot_length=foot_len, foot_width=foot_w, heel_behind_ankle=heel,
        hip_width=hip_w, neck_length=neck, shoulder_width=sh_w, shoulder_below_supr=sh_b,
        elbow_flexion=elbow, transducers=td, joint_ranges=ranges,
        friction=get(con, 'friction', 'contact', lo=0.0, lo_open=True),
        torsional_friction=get(con, 'torsional_friction', 'contact', lo=0.0, hi=0.05),
        cone=_choice(con, 'cone', 'contact', FRICTION_CONES),
        impratio=get(con, 'impratio', 'contact', lo=1.0, hi=100.0),
        solref=tuple(get_vec(con, 'solref', 'contact', 2)),
        solimp=tuple(get_vec(con, 'solimp', 'contact', 3)),
        timestep=get(sim, 'timestep', 'simulation', lo=1e-5, hi=0.02),
        gravity=get(sim, 'gravity', 'simulation', lo=0.0, lo_open=True, hi=30.0))


def load_params(path: str | os.PathLike | None = None) -> BipedParams:
    """Load and validate a biped parameter file (default: config/biped.yaml)."""
    p = Path(path) if path is not None else default_config_path()
    data = load_yaml(p)
    try:
        return parse_params(data, str(p))
    except ConfigError as exc:
        raise ConfigError(f'{p}: {exc}') from None


@dataclass(frozen=True)
class InputLimits:
    """Physical limits of the plant's inputs (``limits`` of config/biped.yaml)."""

    max_torque: float        #: N m, per drive command
    max_push_force: float    #: N, magnitude of a push


def load_limits(path: str | os.PathLike | None = None) -> InputLimits:
    """Load the ``limits`` section of a biped parameter file (default: config/biped.yaml)."""
    p = Path(path) if path is not None else default_config_path()
    data = load_yaml(p)
    try:
        lim = get(data, 'limits', '', 'map')
        return InputLimits(
            max_torque=get(lim, 'max_torque', 'limits', lo=0.0, lo_open=True, hi=1e6),
            max_push_force=get(lim, 'max_push_force', 'limits', lo=0.0, hi=1e7))
    except ConfigError as exc:
        raise ConfigError(f'{p}: {exc}') from None


def fingerprint(params: BipedParams) -> str:
    """Return a short hash of the mechanism ``params`` describe (not of where it was read).

    Two parameter files that give the same segments, geometry, transducers, ranges, contact
    and simulation settings have the same fingerprint; a synergy records the one it was
    synthesized for (:meth:`biped_control.synergy_file.Synergy.check_biped`).
    """
    import dataclasses
    import hashlib
    import json
    d = dataclasses.asdict(params)
    d.pop('source', None)
    text = json.dumps(d, sort_keys=True, default=lambda v: v.tolist() if hasattr(v, 'tolist')
                      else str(v))
    return hashlib.sha256(text.encode()).hexdigest()[:16]
