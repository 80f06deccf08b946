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

"""The mechanical biped model of Fig. 3, built as a MuJoCo model from config/biped.yaml.

Structure (x forward, y left, z up; every angle in radians):

* ``pelvis`` carries a free joint (the plant's floating base).  Its origin is the mid-point of
  the two hip joint centres.
* ``trunk`` turns on ``trunk_pitch`` (the paper's psi, forward lean positive) at the lumbar joint
  (the top of the pelvis segment); the chest, head, upper arms and forearms (hands merged) ride
  on it rigidly ("biped model with fixed upper extremities", Fig. 7).
* each leg: ``{l,r}_hip_roll`` (about -x), ``{l,r}_hip_pitch`` (about -y, flexion positive),
  ``{l,r}_knee`` (about +y, flexion positive), ``{l,r}_ankle_pitch`` (about -y, dorsiflexion
  positive), ``{l,r}_ankle_roll`` (about +x).
* the frontal degree of freedom theta (the paper's vartheta) is a parallelogram: all four roll
  joints equal theta, so that both legs tilt by theta in the frontal plane while the pelvis
  stays level and the feet stay flat.  In the plant, equality constraints tie the three other
  roll joints to ``l_hip_roll``; the frontal drive acts on that master joint.
* each foot meets the ground only at the three transducer pads A, B, C of Fig. 9 (spheres),
  each with a touch sensor; the trunk carries a gyroscope and an accelerometer.

Internal coordinates (the paper's phi, internal synergy) are collected in the order of
:data:`COORDS`: the six programmed joints of Fig. 18, then psi and theta.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import mujoco
import numpy as np

from ..names import (COMPENSATING, COORDS, PROGRAM_JOINTS, ROLL_JOINTS,  # noqa: F401
                     SIDES, TRANSDUCERS)
from ..params import BipedParams, load_params

_RANGE_KEY = {'ankle_pitch': 'ankle_pitch', 'knee': 'knee', 'hip_pitch': 'hip_pitch'}


def _f(*v: float) -> str:
    return ' '.join(f'{x:.9g}' for x in v)


def _inertial(pos, mass, diag) -> str:
    return f'<inertial pos="{_f(*pos)}" mass="{mass:.9g}" diaginertia="{_f(*diag)}"/>'


def _merge(parts):
    """Combine point-mass+inertia parts (pos, mass, diag) into one (parallel-axis theorem)."""
    m = sum(p[1] for p in parts)
    c = sum(np.asarray(p[0]) * p[1] for p in parts) / m
    inertia = np.zeros((3, 3))
    for pos, mi, diag in parts:
        r = np.asarray(pos) - c
        inertia += np.diag(diag) + mi * (np.dot(r, r) * np.eye(3) - np.outer(r, r))
    return c, m, np.diag(inertia).copy()


@dataclass(frozen=True)
class FootGeometry:
    """Positions in the foot body frame (origin at the ankle joint)."""

    heel_x: float
    toe_x: float
    sole_z: float
    nominal: np.ndarray      #: the nominal point N of Fig. 9 on the sole
    pads: np.ndarray         #: 3x3 centres of the transducer spheres A, B, C


def foot_geometry(p: BipedParams) -> FootGeometry:
    """Return the heel, toe, sole and transducer positions of a foot."""
    heel_x = -p.heel_behind_ankle * p.foot_length
    td = p.transducers
    sole_z = -p.ankle_height
    n = np.array([td.n_ahead_of_ankle, 0.0, sole_z])
    pads = np.array([[n[0] + x, y, sole_z + td.radius] for x, y in td.points()])
    return FootGeometry(heel_x, heel_x + p.foot_length, sole_z, n, pads)


def build_mjcf(p: BipedParams) -> str:
    """Return the MJCF text of the biped described by ``p``."""
    s = p.segments
    fg = foot_geometry(p)
    td = p.transducers
    lo = {k: np.degrees(v) for k, v in p.joint_ranges.items()}
    pel = s['pelvis']
    lumbar_z = pel.length
    pel_cm_z = pel.length - pel.cm_from_origin      # origin = OMPH (top), other end = MIDH
    # Upper body, in the trunk frame (origin at the lumbar joint = OMPH).
    mt, ut, hd = s['middle_trunk'], s['upper_trunk'], s['head']
    xyph_z = mt.length
    supr_z = xyph_z + ut.length
    midg_z = supr_z + p.neck_length
    trunk_parts = [
        ((0, 0, mt.length - mt.cm_from_origin), mt.mass, mt.inertia),
        ((0, 0, xyph_z + ut.length - ut.cm_from_origin), ut.mass, ut.inertia),
    ]
    head_cm = (0, 0, midg_z + hd.length - hd.cm_from_origin)
    sh_z = supr_z - p.shoulder_below_supr
    ua, fa, hn = s['upper_arm'], s['forearm'], s['hand']
    # forearm with the hand merged: hand CM beyond the wrist along the forearm axis
    fa_c, fa_m, fa_i = _merge([((0, 0, -fa.cm_from_origin), fa.mass, fa.inertia),
                               ((0, 0, -fa.length - hn.cm_from_origin), hn.mass, hn.inertia)])
    tc, tm, ti = _merge(trunk_parts)
    th, sh, ft = s['thigh'], s['shank'], s['foot']
    foot_cm = (fg.heel_x + ft.cm_from_origin, 0.0, fg.sole_z * 0.5)
    # the foot's long axis is x: (about x, about y, about z) = (longitudinal, sagittal, transverse)
    r_f = np.sqrt(ft.inertia / ft.mass)          # (transverse, sagittal, longitudinal) radii
    foot_diag = ft.mass * np.array([r_f[2] ** 2, r_f[1] ** 2, r_f[0] ** 2])
    rng = {k: _f(*lo[k]) for k in lo}
    legs = []
    for side, sy in (('l', 1.0), ('r', -1.0)):
        pads = '\n'.join(
            f'          <geom name="{side}_pad_{nm}" type="sphere" size="{td.radius:.9g}" '
            f'pos="{_f(*c)}" class="pad"/>\n'
            f'          <site name="{side}_site_{nm}" type="sphere" size="{1.6 * td.radius:.9g}" '
            f'pos="{_f(*c)}"/>'
            for nm, c in zip(TRANSDUCERS, fg.pads))
        legs.append(f"""
    <body name="{side}_thigh" pos="0 {sy * p.hip_width / 2:.9g} 0">
      <joint name="{side}_hip_roll" axis="-1 0 0" class="roll"/>
      <joint name="{side}_hip_pitch" axis="0 -1 0" range="{rng['hip_pitch']}"/>
      {_inertial((0, 0, -th.cm_from_origin), th.mass, th.inertia)}
      <geom type="capsule" fromto="0 0 0 0 0 {-th.length:.9g}" size="0.06" class="visual"/>
      <body name="{side}_shank" pos="0 0 {-th.length:.9g}">
        <joint name="{side}_knee" axis="0 1 0" range="{rng['knee']}"/>
        {_inertial((0, 0, -sh.cm_from_origin), sh.mass, sh.inertia)}
        <geom type="capsule" fromto="0 0 0 0 0 {-sh.length:.9g}" size="0.045" class="visual"/>
        <body name="{side}_foot" pos="0 0 {-sh.length:.9g}">
          <joint name="{side}_ankle_pitch" axis="0 -1 0" range="{rng['ankle_pitch']}"/>
          <joint name="{side}_ankle_roll" axis="1 0 0" class="roll"/>
          {_inertial(foot_cm, ft.mass, foot_diag)}
          <geom type="box" pos="{(fg.heel_x + fg.toe_x) / 2:.9g} 0 {fg.sole_z / 2 + 0.005:.9g}"
                size="{p.foot_length / 2:.9g} {p.foot_width / 2:.9g} {-fg.sole_z / 2 - 0.005:.9g}"
                class="visual"/>
          <site name="{side}_sole" pos="{_f(*fg.nominal)}" size="0.005"/>
{pads}
        </body>
      </body>
    </body>""")
    arms = []
    for side, sy in (('l', 1.0), ('r', -1.0)):
        e = p.elbow_flexion
        arms.append(f"""
      <body name="{side}_upper_arm" pos="0 {sy * p.shoulder_width / 2:.9g} {sh_z:.9g}">
        {_inertial((0, 0, -ua.cm_from_origin), ua.mass, ua.inertia)}
        <geom type="capsule" fromto="0 0 0 0 0 {-ua.length:.9g}" size="0.04" class="visual"/>
        <body name="{side}_forearm" pos="0 0 {-ua.length:.9g}" euler="0 {-math.degrees(e):.9g} 0">
          {_inertial(fa_c, fa_m, fa_i)}
          <geom type="capsule" fromto="0 0 0 0 0 {-fa.length:.9g}" size="0.035" class="visual"/>
        </body>
      </body>""")
    fr = _f(*lo['frontal'])
    touch = '\n'.join(f'    <touch name="{sd}_{nm}" site="{sd}_site_{nm}"/>'
                      for sd in SIDES for nm in TRANSDUCERS)
    return f"""<mujoco model="biped_vukobratovic_stepanenko_1972">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{p.timestep:.9g}" gravity="0 0 {-p.gravity:.9g}" integrator="implicitfast"
          cone="{p.cone}" impratio="{p.impratio:.9g}"/>
  <default>
    <joint damping="0" armature="0" limited="true"/>
    <default class="roll"><joint range="{fr}"/></default>
    <default class="visual"><geom contype="0" conaffinity="0" rgba="0.7 0.7 0.8 1"/></default>
    <default class="pad">
      <geom contype="1" conaffinity="0" condim="{4 if p.torsional_friction > 0 else 3}"
            friction="{p.friction:.9g} {p.torsional_friction:.9g} 0.0001"
            solref="{_f(*p.solref)}" solimp="{_f(*p.solimp)}" rgba="0.9 0.3 0.2 1"/>
    </default>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 1" contype="0" conaffinity="1"
          friction="{p.friction:.9g} {p.torsional_friction:.9g} 0.0001" solref="{_f(*p.solref)}"
          solimp="{_f(*p.solimp)}"/>
    <body name="pelvis" pos="0 0 {p.leg_length + p.ankle_height:.9g}">
      <freejoint name="root"/>
      {_inertial((0, 0, pel_cm_z), pel.mass, pel.inertia)}
      <geom type="box" size="0.08 {p.hip_width / 2 + 0.04:.9g} {pel.length / 2:.9g}"
            pos="0 0 {pel.length / 2:.9g}" class="visual"/>
      <body name="trunk" pos="0 0 {lumbar_z:.9g}">
        <joint name="trunk_pitch" axis="0 1 0" range="{_f(*lo['trunk_pitch'])}"/>
        {_inertial(tc, tm, ti)}
        <geom type="box" size="0.1 0.15 {supr_z / 2:.9g}" pos="0 0 {supr_z / 2:.9g}"
              class="visual"/>
        <site name="imu" pos="0 0 {supr_z / 2:.9g}" size="0.01"/>
        <body name="head" pos="0 0 0">
          {_inertial(head_cm, hd.mass, hd.inertia)}
          <geom type="sphere" size="0.1" pos="{_f(*head_cm)}" class="visual"/>
        </body>{''.join(arms)}
      </body>{''.join(legs)}
    </body>
  </worldbody>
  <equality>
    <joint joint1="r_hip_roll" joint2="l_hip_roll" polycoef="0 1 0 0 0" solref="0.002 1"/>
    <joint joint1="l_ankle_roll" joint2="l_hip_roll" polycoef="0 1 0 0 0" solref="0.002 1"/>
    <joint joint1="r_ankle_roll" joint2="l_hip_roll" polycoef="0 1 0 0 0" solref="0.002 1"/>
  </equality>
  <actuator>
{chr(10).join(f'    <motor name="{j}" joint="{j}"/>' for j in PROGRAM_JOINTS + ('trunk_pitch',))}
    <motor name="frontal" joint="l_hip_roll"/>
  </actuator>
  <sensor>
{touch}
    <gyro name="gyro" site="imu"/>
    <accelerometer name="accel" site="imu"/>
    <framequat name="trunk_quat" objtype="site" objname="imu"/>
  </sensor>
</mujoco>
"""


class BipedModel:
    """The MuJoCo biped plus the index bookkeeping every other module needs.

    ``model`` is the plant (contacts, equality constraints, limits); ``analysis`` is the same
    mechanism with every constraint disabled, used for the inverse dynamics of the synthesis
    (the ground reaction is then the wrench on the free joint).
    """

    def __init__(self, params: BipedParams | None = None):
        """Build the plant and analysis models from ``params`` (default: config/biped.yaml)."""
        self.params = params if params is not None else load_params()
        self.xml = build_mjcf(self.params)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.analysis = mujoco.MjModel.from_xml_string(self.xml)
        self.analysis.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.foot = foot_geometry(self.params)
        m = self.model
        self.nq, self.nv = m.nq, m.nv
        jid = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)
               for n in PROGRAM_JOINTS + ('trunk_pitch',) + ROLL_JOINTS}
        self.qadr = {n: int(m.jnt_qposadr[i]) for n, i in jid.items()}
        self.dadr = {n: int(m.jnt_dofadr[i]) for n, i in jid.items()}
        self.body = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
                     for n in ('pelvis', 'trunk', 'l_foot', 'r_foot')}
        self.sole_site = {sd: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f'{sd}_sole')
                          for sd in SIDES}
        # The map from the 8 internal coordinates (COORDS) to the generalized velocities.
        self.coord_to_dof = np.zeros((m.nv, len(COORDS)))
        for k, name in enumerate(COORDS):
            if name == 'frontal':
                for r in ROLL_JOINTS:
                    self.coord_to_dof[self.dadr[r], k] = 1.0
            else:
                self.coord_to_dof[self.dadr[name], k] = 1.0
        self.total_mass = float(np.sum(m.body_mass))
        self.pad_geom = {(sd, nm): mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f'{sd}_pad_{nm}')
                         for sd in SIDES for nm in TRANSDUCERS}

    def set_coords(self, qpos: np.ndarray, coords: np.ndarray) -> None:
        """Write the 8 internal coordinates into a full qpos vector (roll joints = theta)."""
        for k, name in enumerate(COORDS[:-1]):
            qpos[self.qadr[name]] = coords[k]
        for r in ROLL_JOINTS:
            qpos[self.qadr[r]] = coords[-1]

    def get_coords(self, qpos: np.ndarray) -> np.ndarray:
        """Read the 8 internal coordinates from a full qpos vector (theta from l_hip_roll)."""
        out = np.array([qpos[self.qadr[n]] for n in COORDS[:-1]] + [qpos[self.qadr['l_hip_roll']]])
        return out

    def coord_velocity(self, qvel: np.ndarray) -> np.ndarray:
        """Read the 8 internal coordinate rates from a full qvel vector."""
        return np.array([qvel[self.dadr[n]] for n in COORDS[:-1]]
                        + [qvel[self.dadr['l_hip_roll']]])

    def range_of(self, coord: str) -> tuple:
        """Return the (lo, hi) range in radians of an internal coordinate."""
        if coord in COMPENSATING:
            return self.params.joint_ranges['trunk_pitch' if coord == 'trunk_pitch' else 'frontal']
        return self.params.joint_ranges[coord[2:]]
