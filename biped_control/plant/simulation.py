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

"""The plant of Fig. 18: the MuJoCo biped simulated with contacts, drives and sensors.

This is the pure core of the later plant-simulator node: one ``MjData`` on ``bm.model`` (the
biped with its ground contacts at the transducer pads, the roll parallelogram's equality
constraints and the joint limits), advanced by ``mj_step``.

Actuation
    The 8 drive torques come in the order of :data:`biped_control.plant.model.COORDS`; each goes to
    the motor actuator of the same name (gear 1, unlimited), the frontal drive theta to the
    actuator ``frontal`` on the master joint ``l_hip_roll``.  With the equality constraints
    holding all four roll joints equal to theta, the torque on the master is the generalized
    force of theta, i.e. the sum of the four roll-joint torques, which is how
    :meth:`biped_control.synthesis.zmp.ZmpDynamics.joint_loads` defines the frontal load.

Sensors (Fig. 18: the joint transducers, the three pressure transducers per foot of Fig. 9, the
gyroscope of the first compensation method)
    * :meth:`Plant.joint_state`: the 8 internal coordinates and rates (theta from the master).
    * :meth:`Plant.transducer_forces`: the six touch sensors, the normal force on the pads
      ``[l_A, l_B, l_C, r_A, r_B, r_C]``; on level ground the normal force is the vertical one.
      :meth:`Plant.transducer_forces_exact` sums ``mj_contactForce`` per pad geom instead.
    * :meth:`Plant.imu`: gyro and accelerometer in the IMU site frame (on the trunk) and the
      site's world orientation quaternion.
    * :meth:`Plant.zmp`: the measured centre of pressure of the six pad forces, which on level
      ground is the ZMP (the point of the ground about which the horizontal moment of the
      ground reaction vanishes; eq. 35 with the reference point moved to it).

    ``mj_step`` evaluates the sensors before it integrates, so after a step they describe the
    previous state; every reading here first brings the derived quantities up to the current
    state with ``mj_forward`` (once per state change; it alters no state, so trajectories do
    not depend on whether or how often the sensors are read).

Determinism
    MuJoCo's single-threaded step is a deterministic function of the state, the controls and
    the applied forces; :class:`Plant` keeps no other state (the push timer counts physics
    steps, not wall time), so equal inputs give bit-identical trajectories.
"""

from __future__ import annotations

import copy
import math
from typing import Sequence

import mujoco
import numpy as np

from .model import BipedModel, COORDS, SIDES, TRANSDUCERS
from ..blocks.servo import PneumaticServo, ServoParams
from ..names import TRANSDUCER_ORDER  # noqa: F401 (the plant's public name for it)
from ..synergy_file import CONTACT_NAMES
from ..synthesis.zmp import ZmpDynamics

#: Trunk tilt from the vertical beyond which the biped counts as fallen.
FALL_TILT = math.radians(45.0)


class Plant:
    """The simulated biped: reset from a synergy, torque input, sensor outputs, perturbations.

    ``fall_height`` [m] is the pelvis height below which :meth:`fallen` is True (default: half
    the standing hip height, leg length plus ankle height).

    ``rigid_parallelogram`` (default True) runs on a private copy of the model whose three
    equality constraints of the roll parallelogram also get a hard solimp
    ``(0.99, 0.999, 0.001)`` besides the solref ``(2 timestep, 1)`` that model.py already sets.
    (With MuJoCo's default ``solref = (0.02, 1)`` the parallelogram was a soft spring: under the
    frontal loads of walking the stance ankle roll lagged the master joint by up to 2.3 degrees
    and the swing foot landed on the edge of its support triangle; the synergy assumes the rigid
    mechanism of Fig. 3.)  ``bm.model`` itself is never modified; False simulates it as it is.
    """

    def __init__(self, bm: BipedModel, fall_height: float | None = None,
                 rigid_parallelogram: bool = True, mass_scale: float = 1.0,
                 drives: ServoParams | None = None):
        """Create the simulation data (on a stiffened copy of ``bm.model`` by default).

        ``mass_scale`` multiplies every body's mass and inertia of the simulated biped (not of
        ``bm``, from which the synergy and the feedforward were computed): a model error.
        ``drives`` (the 8 drives' ServoParams, (8,) arrays in COORDS order; None: torque
        input) makes the plant simulate the pneumatic drives of Fig. 18 too: :meth:`step` then
        takes the servos' valve demands, and at every physics step each drive closes its
        tachometer loop on its own rate, lags and saturates
        (:meth:`biped_control.blocks.servo.PneumaticServo.drive`); :attr:`torques` are the
        drive torques.
        """
        self.bm = bm
        if not mass_scale > 0:
            raise ValueError(f'mass_scale must be positive, got {mass_scale}')
        if rigid_parallelogram or mass_scale != 1.0:
            self.model = copy.deepcopy(bm.model)
        else:
            self.model = bm.model
        if rigid_parallelogram:
            self.model.eq_solref[:] = (2.0 * float(bm.model.opt.timestep), 1.0)
            self.model.eq_solimp[:, :3] = (0.99, 0.999, 0.001)
        if mass_scale != 1.0:
            self.model.body_mass[1:] *= mass_scale
            self.model.body_inertia[1:] *= mass_scale
        self.data = mujoco.MjData(self.model)
        m = self.model
        p = bm.params
        self.timestep = float(m.opt.timestep)
        self.standing_height = float(p.leg_length + p.ankle_height)
        self.fall_height = 0.5 * self.standing_height if fall_height is None else fall_height
        self.pad_radius = float(p.transducers.radius)
        self._act = np.array([mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
                              for n in COORDS])
        if np.any(self._act < 0):
            raise ValueError('the model lacks a motor actuator for every coordinate of COORDS')
        self._touch = np.array([self._sensor_adr(n) for n in TRANSDUCER_ORDER])
        self._gyro = self._sensor_adr('gyro')
        self._accel = self._sensor_adr('accel')
        self._quat = self._sensor_adr('trunk_quat')
        self._pad_geoms = np.array([bm.pad_geom[(sd, nm)] for sd in SIDES for nm in TRANSDUCERS])
        self._pad_index = {int(g): k for k, g in enumerate(self._pad_geoms)}
        self._pelvis = bm.body['pelvis']
        self._trunk = bm.body['trunk']
        self._zd = ZmpDynamics(bm)
        self._push_body = -1
        self._push_steps = 0
        self._fresh = False
        self._cf = np.zeros(6)
        self.drives = None if drives is None else PneumaticServo(drives, np.zeros(len(COORDS)))
        self.reset()

    def _sensor_adr(self, name: str) -> int:
        sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            raise ValueError(f'the model has no sensor {name!r}')
        return int(self.model.sensor_adr[sid])

    # ------------------------------------------------------------------ state
    @property
    def time(self) -> float:
        """Return the simulation time [s] since the last reset."""
        return float(self.data.time)

    def reset(self) -> None:
        """Reset to the model's default state (zero pose, at rest, no push, time 0)."""
        mujoco.mj_resetData(self.model, self.data)
        self._push_body, self._push_steps = -1, 0
        self._fresh = False

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Set the full MuJoCo state (time 0, no controls, no push)."""
        self.reset()
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel

    def reset_from_synergy(self, syn, t: float = 0.0, settle: bool = True) -> dict:
        """Put the biped in the synergy's pose and motion at phase ``t`` (time restarts at 0).

        The internal coordinates are ``phi(t)``, ``phi'(t)`` of the function generators
        (:meth:`synthesis.synergy.Synergy.evaluate`); the floating base follows from the
        anchor foot on the ground in its contact phase at ``t`` (flat with its sole point N at
        the synergy's ``anchor_pos``, or rolling on its heel or toe pads:
        :meth:`synthesis.zmp.ZmpDynamics.place`, the analysis kinematics under which the
        synergy was computed).  Beyond the first period the footprints move on
        by one stride per period.  The pad spheres of radius r have their centres r above the
        sole, so with the sole on the ground they touch it; with ``settle`` the whole biped is
        then lowered by the penetration at which the soft contacts carry the vertical ground
        reaction the synergy requires at ``t`` with the drives at the nominal loads
        (:meth:`settle_depth`), so that the first step starts without a bounce.  The drives are
        left at those nominal loads (``data.ctrl``), so the first sensor reading is consistent
        with the synergy.

        Returns a dict with the phase ``t``, the anchor side, its position, the required ground
        force, the nominal loads at ``t`` and the lowering.
        """
        T = syn.period
        k, u = divmod(float(t), T)
        n = len(syn.t)
        i = max(int(np.searchsorted(syn.t, u, side='right')) - 1, 0)
        anchor = 'lr'[int(syn.anchor[i])]
        stride = 2.0 * (syn.anchor_pos[n // 2] - syn.anchor_pos[0])
        stride[1] = 0.0
        pos = np.asarray(syn.anchor_pos[i], dtype=float) + k * stride
        phi, dphi, ddphi = (np.asarray(syn.evaluate(float(t), nu=nu), dtype=float)
                            for nu in (0, 1, 2))
        j = (i + 1) % n
        w = (u - syn.t[i]) / (syn.t[1] - syn.t[0])
        loads = (1.0 - w) * syn.loads[i] + w * syn.loads[j]
        pivot = CONTACT_NAMES.get(int(syn.contact[i, 0]), 'flat')
        self._zd.place(phi, dphi, ddphi, anchor, pos, pivot)
        F, _ = self._zd.ground_wrench()
        self.set_state(self._zd.data.qpos, self._zd.data.qvel)
        dz = self.settle_depth(F[2], loads, ground_z=float(pos[2])) if settle else 0.0
        self.data.qpos[2] -= dz
        self.data.ctrl[self._act] = loads
        if self.drives is not None:
            self.drives.reset(loads)
        self._fresh = False
        return {'t': float(t), 'anchor': anchor, 'anchor_pos': pos, 'ground_force': F,
                'loads': loads, 'settle_depth': dz}

    def reset_standing(self, coords: Sequence[float] | None = None, anchor: str = 'l',
                       anchor_pos: Sequence[float] = (0.0, 0.0, 0.0),
                       settle: bool = True) -> float:
        """Put the biped at rest in the pose ``coords`` (default zero: upright, feet level).

        The anchor foot stands flat with its sole point N at ``anchor_pos``; with ``settle`` the
        biped is lowered until the pads carry its weight (:meth:`settle_depth`, drives off).
        Returns the lowering [m].
        """
        c = np.zeros(len(COORDS)) if coords is None else np.asarray(coords, dtype=float)
        self._zd.place(c, None, None, anchor, np.asarray(anchor_pos, dtype=float))
        self.set_state(self._zd.data.qpos, self._zd.data.qvel)
        dz = self.settle_depth(ground_z=float(anchor_pos[2])) if settle else 0.0
        self.data.qpos[2] -= dz
        self._fresh = False
        return dz

    def settle_depth(self, fz: float | None = None, torques8: Sequence[float] | None = None,
                     ground_z: float = 0.0) -> float:
        """Return the depth [m] by which to lower the biped so its pads carry ``fz`` [N].

        The pads' soft contacts (solref, solimp of config/biped.yaml) carry load only when the
        spheres sink into the ground (about 0.03-0.2 mm for the standing biped).  The depth is
        found by bisection: the biped (current pose and velocities) is lowered until the sum of
        the pad forces of ``mj_forward`` with the drives producing ``torques8`` (default: zero)
        equals ``fz`` (default: the weight ``m g``; for a moving biped the vertical ground
        reaction of the inverse dynamics).  The depth is measured from the lowest pad touching
        the ground; the state is left unchanged.  Returns 0 when no pad is within 1 mm of the
        ground.
        """
        m, d = self.model, self.data
        z0 = float(d.qpos[2])
        mujoco.mj_kinematics(m, d)
        lowest = float(np.min(d.geom_xpos[self._pad_geoms, 2])) - self.pad_radius - ground_z
        if lowest > 1e-3:
            return 0.0
        target = self.bm.total_mass * -float(m.opt.gravity[2]) if fz is None else float(fz)
        ctrl = np.array(d.ctrl)
        d.ctrl[self._act] = 0.0 if torques8 is None else np.asarray(torques8, dtype=float)

        def force(dz: float) -> float:
            d.qpos[2] = z0 - lowest - dz
            mujoco.mj_forward(m, d)
            return float(np.sum(self.transducer_forces_exact(refresh=False)))

        lo, hi = 0.0, 1e-4
        while force(hi) < target and hi < 0.01:
            lo, hi = hi, 2.0 * hi
        for _ in range(30):
            mid = 0.5 * (lo + hi)
            if force(mid) < target:
                lo = mid
            else:
                hi = mid
        d.qpos[2] = z0
        d.ctrl[:] = ctrl
        self._fresh = False
        return lowest + 0.5 * (lo + hi)

    # ------------------------------------------------------------------ input
    def step(self, torques8: Sequence[float], n_substeps: int = 1) -> None:
        """Apply the 8 drive inputs (COORDS order, N m) and advance ``n_substeps`` steps.

        The inputs are torques, or with ``drives`` the valve demands of the servos; either is
        held over the steps (zero-order hold).  Each step is one ``mj_step`` of
        ``bm.model.opt.timestep``, with the drives stepped before it on the rates of that
        instant.  A pending :meth:`push` is applied while it lasts.
        """
        tq = np.asarray(torques8, dtype=float)
        if tq.shape != (len(COORDS),):
            raise ValueError(f'need {len(COORDS)} torques (model.COORDS), got shape {tq.shape}')
        if not np.all(np.isfinite(tq)):
            raise ValueError(f'non-finite torque: {tq}')
        m, d = self.model, self.data
        drives = self.drives
        if drives is None:
            d.ctrl[self._act] = tq
        for _ in range(int(n_substeps)):
            if drives is not None:
                d.ctrl[self._act] = drives.drive(self.timestep, tq,
                                                 self.bm.coord_velocity(d.qvel))
            if self._push_steps > 0:
                self._push_steps -= 1
                if self._push_steps == 0:
                    d.xfrc_applied[self._push_body] = 0.0
            mujoco.mj_step(m, d)
            if self._push_steps == 0 and self._push_body >= 0:
                d.xfrc_applied[self._push_body] = 0.0
                self._push_body = -1
        self._fresh = False

    @property
    def torques(self) -> np.ndarray:
        """Return the 8 drive torques applied over the last step [N m] (COORDS order)."""
        return np.array(self.data.ctrl[self._act])

    def push(self, body: str, force3: Sequence[float], duration: float) -> None:
        """Apply the world force ``force3`` [N] at the CoM of ``body`` for ``duration`` [s].

        A perturbation through ``data.xfrc_applied``; it lasts ``round(duration / timestep)``
        physics steps of the following :meth:`step` calls (at least one), then is removed.
        A new push replaces a pending one.
        """
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            raise ValueError(f'no body named {body!r}')
        f = np.asarray(force3, dtype=float)
        if f.shape != (3,):
            raise ValueError(f'force3 must have 3 entries, got shape {f.shape}')
        if self._push_body >= 0:
            self.data.xfrc_applied[self._push_body] = 0.0
        self.data.xfrc_applied[bid, :3] = f
        self._push_body = bid
        self._push_steps = max(1, int(round(duration / self.timestep)))

    # ------------------------------------------------------------------ sensors
    def _refresh(self) -> None:
        if not self._fresh:
            mujoco.mj_forward(self.model, self.data)
            self._fresh = True

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (q8, dq8): the 8 internal coordinates [rad] and rates [rad/s] (COORDS)."""
        d = self.data
        return self.bm.get_coords(d.qpos), self.bm.coord_velocity(d.qvel)

    def transducer_forces(self) -> np.ndarray:
        """Return the six pad forces [N] from the touch sensors (TRANSDUCER_ORDER)."""
        self._refresh()
        return np.array(self.data.sensordata[self._touch])

    def transducer_forces_exact(self, refresh: bool = True) -> np.ndarray:
        """Return the six vertical pad forces [N] from ``mj_contactForce`` (TRANSDUCER_ORDER).

        Every active contact of a pad geom contributes the world z component of the contact
        force the ground exerts on the pad (the contact frame's first axis is the normal, from
        geom1 to geom2).
        """
        if refresh:
            self._refresh()
        m, d = self.model, self.data
        out = np.zeros(6)
        cf = self._cf
        for i in range(d.ncon):
            c = d.contact[i]
            if c.efc_address < 0:
                continue
            g1, g2 = int(c.geom1), int(c.geom2)
            k, sgn = self._pad_index.get(g2), 1.0
            if k is None:
                k, sgn = self._pad_index.get(g1), -1.0
            if k is None:
                continue
            mujoco.mj_contactForce(m, d, i, cf)
            frame = c.frame.reshape(3, 3)
            out[k] += sgn * float(frame[:, 2] @ cf[:3])
        return out

    def imu(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return (gyro (3,) rad/s, accel (3,) m/s^2, trunk quaternion (4,) w x y z).

        Gyro and accelerometer are in the IMU site frame (on the trunk); the quaternion is the
        site's world orientation (the site frame is the trunk frame).
        """
        self._refresh()
        s = self.data.sensordata
        return (np.array(s[self._gyro:self._gyro + 3]), np.array(s[self._accel:self._accel + 3]),
                np.array(s[self._quat:self._quat + 4]))

    def pad_positions(self) -> np.ndarray:
        """Return the (6, 3) world positions of the pads' ground points (TRANSDUCER_ORDER)."""
        self._refresh()
        p = np.array(self.data.geom_xpos[self._pad_geoms])
        p[:, 2] -= self.pad_radius
        return p

    def zmp(self, forces: np.ndarray | None = None, threshold: float = 1.0) -> np.ndarray:
        """Return the measured ZMP (3,): the centre of pressure of the six pad forces.

        ``p = sum_k F_k r_k / sum_k F_k`` over the pads' ground points ``r_k`` (the vertical
        forces have no horizontal moment about it; on level ground this is the ZMP).
        ``forces`` defaults to :meth:`transducer_forces`.  NaN when the total force is below
        ``threshold`` [N] (no support: flight or fallen over).
        """
        f = self.transducer_forces() if forces is None else np.asarray(forces, dtype=float)
        tot = float(np.sum(f))
        if not tot > threshold:
            return np.full(3, np.nan)
        return f @ self.pad_positions() / tot

    def sole_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Return (position (3,), rotation (3, 3)) of the sole point N of foot ``side``."""
        self._refresh()
        sid = self.bm.sole_site[side]
        return np.array(self.data.site_xpos[sid]), np.array(self.data.site_xmat[sid]).reshape(3, 3)

    def base_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (position (3,), quaternion (4,) w x y z) of the pelvis (the floating base)."""
        d = self.data
        return np.array(d.qpos[0:3]), np.array(d.qpos[3:7])

    def trunk_tilt(self) -> float:
        """Return the angle [rad] between the trunk's long axis and the world vertical."""
        self._refresh()
        z = self.data.xmat[self._trunk].reshape(3, 3)[2, 2]
        return float(math.acos(min(1.0, max(-1.0, z))))

    def fallen(self) -> bool:
        """Return True when the pelvis is below ``fall_height`` or the trunk tilts over 45 deg."""
        return bool(self.data.qpos[2] < self.fall_height or self.trunk_tilt() > FALL_TILT)

    def instability(self) -> str | None:
        """Return why the simulation is unstable since the last reset, or None.

        MuJoCo answers a NaN, inf or huge qpos, qvel or qacc with a warning and a reset of
        its state (the biped jumps to the origin, the time to 0): the warning counters
        survive the reset, so any of them set, or a non-finite state, means the run is void.
        """
        d = self.data
        for w in (mujoco.mjtWarning.mjWARN_BADQPOS, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQACC):
            if d.warning[int(w)].number > 0:
                return (f'MuJoCo {w.name} (NaN, inf or huge value at DOF '
                        f'{d.warning[int(w)].lastinfo}): it reset the simulation')
        if not (np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel))):
            return 'the state holds NaN or inf'
        return None

    def contact_slip(self) -> np.ndarray:
        """Return the (6,) horizontal speeds [m/s] of the pads' ground points (0 when unloaded).

        A diagnostic of foot slip: a pad carrying load should not move along the ground.
        """
        self._refresh()
        m, d = self.model, self.data
        out = np.zeros(6)
        v = np.zeros(6)
        loaded = self.transducer_forces() > 1.0
        for k, g in enumerate(self._pad_geoms):
            if loaded[k]:
                mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_GEOM, int(g), v, 0)
                out[k] = math.hypot(v[3], v[4])
        return out
