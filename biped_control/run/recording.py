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

"""Run records: a rosbag2 (MCAP) of the graph's topics, read back into arrays, and plots.

Writing uses rosbags (no ros2 CLI): :class:`BagWriter` takes the serialized CDR bytes of each
message as rclpy delivers them with ``raw=True`` subscriptions and writes the bag as rosbag2
Jazzy does (``ros2 bag record -s mcap``): metadata version 9, ``ros_distro: jazzy``, absolute
topic names, the publishers' QoS and the RIHS01 type hash of each topic.  :func:`read_run`
reads a bag back into numpy arrays; :func:`run_plots` draws joint tracking against the
synergy, the measured ZMP against the support polygon, and the psi-theta phase plane.
"""

from __future__ import annotations

import math

from pathlib import Path

import numpy as np

from ..stamps import stamp_seconds

#: The topics a run records, with their ROS 2 message types.  Not joint_commands: the torques
#: applied over a tick are the effort of the next joint_states, and recording the 8 commands
#: would cost the recorder 8 callbacks per tick.
RECORDED = {
    'joint_states': 'sensor_msgs/msg/JointState',
    'foot_forces': 'sensor_msgs/msg/JointState',
    'imu': 'sensor_msgs/msg/Imu',
    'base_pose': 'geometry_msgs/msg/PoseStamped',
    'compensation': 'sensor_msgs/msg/JointState',
    'transducer_feedback': 'sensor_msgs/msg/JointState',
    'stability_margin': 'geometry_msgs/msg/Vector3Stamped',
}

#: The recorded types whose first field is a std_msgs/Header (the recorder's bag time).
STAMPED = ('sensor_msgs/msg/JointState', 'sensor_msgs/msg/Imu', 'geometry_msgs/msg/PoseStamped',
           'geometry_msgs/msg/Vector3Stamped')


#: The ROS distribution a bag says it was recorded with (rosbag2 metadata ``ros_distro``).
ROS_DISTRO = 'jazzy'
#: rosbag2 Jazzy's metadata version.
BAG_VERSION = 9


def offered_qos():
    """Return the QoS the graph's publishers offer, as rosbag2 records it from DDS discovery.

    Reliable and volatile (nodes.common.QOS_CONTROL); discovery reports neither history nor
    depth, and the deadline, lifespan and lease duration as infinite.
    """
    from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                    QosReliability, QosTime)
    inf = QosTime(9223372036, 854775807)                 # RMW_DURATION_INFINITE
    return Qos(QosHistory.UNKNOWN, 0, QosReliability.RELIABLE, QosDurability.VOLATILE,
               inf, inf, QosLiveliness.AUTOMATIC, inf, False)


def absolute_topic(topic: str) -> str:
    """Return the fully qualified name of a topic of the root namespace (``/joint_states``)."""
    return topic if topic.startswith('/') else '/' + topic


def _as_rosbag2_jazzy(storage) -> None:
    """Make rosbags' MCAP storage write what rosbag2 Jazzy writes (rosbags 0.11 internals).

    Each channel's metadata gets ``topic_type_hash`` beside ``offered_qos_profiles``, and the
    bag's serialized metadata says ``ros_distro: jazzy`` instead of ``rosbags``.
    """
    from io import BytesIO

    from rosbags.rosbag2 import storage_mcap as sm

    def add_connection(connection, offered_qos_profiles: str) -> None:
        meta = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', connection.digest)):
            sm.write_string(meta, key)
            sm.write_string(meta, value)
        storage.channels.append(sm.Channel(connection.id, connection.msgtype, connection.topic,
                                           connection.ext.serialization_format,
                                           meta.getvalue()))
        storage.channel_stats[connection.id] = 0
        sm.write_channel(storage.chunk.bio, storage.channels[-1], storage.schemas)

    close = storage.close
    storage.add_connection = add_connection
    storage.close = lambda version, metadata: close(version, _jazzy(metadata))


def _jazzy(metadata: str) -> str:
    """Return rosbags' metadata YAML text with ``ros_distro: jazzy``."""
    return metadata.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}')


class BagWriter:
    """A rosbag2 MCAP writer for raw CDR messages of the recorded topics."""

    def __init__(self, path: Path, topics: dict = RECORDED):
        """Open a new bag at ``path`` (a folder that must not exist yet)."""
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import get_typestore, Stores
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.path = Path(path)
        self.writer = Writer(self.path, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self.writer.open()
        _as_rosbag2_jazzy(self.writer.storage)
        self.conn = {}
        for t, ty in topics.items():
            c = self.writer.add_connection(absolute_topic(t), ty, typestore=self.typestore,
                                           offered_qos_profiles=[offered_qos()])
            self.conn[t] = self.conn[absolute_topic(t)] = c
        self.count = 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Append one serialized message received at ``stamp_ns`` (sim time, ns; clamped to 0)."""
        self.writer.write(self.conn[topic], min(max(int(stamp_ns), 0), 2 ** 63 - 1), data)
        self.count += 1

    def close(self) -> None:
        """Finish the bag (writes its metadata; a second call does nothing)."""
        if self.writer.storage is None:
            return
        self.writer.close()
        meta = self.path / 'metadata.yaml'
        meta.write_text(_jazzy(meta.read_text()))


def _last_per_stamp(stamps: np.ndarray) -> np.ndarray:
    """Return the indices of the last message of each distinct stamp, in order."""
    _, first_rev = np.unique(stamps[::-1], return_index=True)
    return np.sort(len(stamps) - 1 - first_rev)


def read_run(path: Path) -> dict:
    """Return the recorded joint states (one per tick), forces, poses and dM of a bag as arrays.

    With a stability_monitor in the graph also ``margin`` (N, 3: the frontal, the sagittal and
    the smaller margin of eqs. 72-74, per tick) and ``tm`` (their stamps, s).

    rosbags reads the MCAP file and deserializes the messages (the CDR bytes as received off
    the wire; rclpy's ``serialize_message`` pads a message with empty float64 sequences, such
    as foot_forces, with bytes rosbags rejects).  Topics match with or without their leading
    ``/`` (older bags have relative names); other topics (imu, markers) are not decoded.
    """
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import get_typestore, Stores
    typestore = get_typestore(Stores.ROS2_JAZZY)
    out = {'t': [], 'q': [], 'dq': [], 'tau': [], 'forces': [], 'base': [], 'tf': [], 'tb': [],
           'compensation': [], 'tc': [], 'margin': [], 'tm': []}
    with Reader(Path(path)) as r:
        used = [c for c in r.connections if c.topic.lstrip('/') in
                ('joint_states', 'foot_forces', 'compensation', 'base_pose',
                 'stability_margin')]
        for conn, stamp, raw in r.messages(connections=used):
            msg = typestore.deserialize_cdr(raw, conn.msgtype)
            topic = conn.topic.lstrip('/')
            if topic == 'joint_states':
                out['t'].append(stamp_seconds(msg.header.stamp))
                out['q'].append(np.array(msg.position))
                out['dq'].append(np.array(msg.velocity))
                out['tau'].append(np.array(msg.effort))
            elif topic == 'foot_forces':
                out['forces'].append(np.array(msg.effort))
                out['tf'].append(stamp)
            elif topic == 'compensation':
                out['compensation'].append(np.array(msg.effort))
                out['tc'].append(stamp_seconds(msg.header.stamp))
            elif topic == 'stability_margin':
                v = msg.vector
                out['margin'].append(np.array([v.x, v.y, v.z]))
                out['tm'].append(stamp_seconds(msg.header.stamp))
            elif topic == 'base_pose':
                p, o = msg.pose.position, msg.pose.orientation
                out['base'].append(np.array([p.x, p.y, p.z, o.w, o.x, o.y, o.z]))
                out['tb'].append(stamp)
    res = {k: np.array(v) for k, v in out.items()}
    if len(res['t']):
        # a lock-step plant re-publishes a tick until every servo answered: keep the last
        # message of each tick, for every stream
        keep = _last_per_stamp(res['t'])
        for k in ('t', 'q', 'dq', 'tau'):
            res[k] = res[k][keep]
    for k, tk in (('compensation', 'tc'), ('forces', 'tf'), ('base', 'tb'), ('margin', 'tm')):
        if len(res[tk]):
            keep = _last_per_stamp(res[tk])
            res[k], res[tk] = res[k][keep], res[tk][keep]
    return res


def measured_zmp(run: dict, bm) -> dict:
    """Return the measured ZMP (CoP of the six pad forces) and the loaded pads, per tick.

    The pad positions come from the model's kinematics at the recorded base pose and joint
    angles (biped_control.plant.model: roll joints = theta).
    """
    import mujoco
    m, d = bm.model, mujoco.MjData(bm.model)
    geoms = [bm.pad_geom[(sd, nm)] for sd in ('l', 'r') for nm in ('A', 'B', 'C')]
    n = min(len(run['q']), len(run['base']), len(run['forces']))
    zmp = np.full((n, 2), np.nan)
    pads = np.zeros((n, 6, 2))
    for i in range(n):
        d.qpos[:7] = run['base'][i]
        bm.set_coords(d.qpos, run['q'][i])
        mujoco.mj_kinematics(m, d)
        pads[i] = d.geom_xpos[geoms, :2]
        f = np.clip(run['forces'][i], 0.0, None)
        if f.sum() > 1.0:
            zmp[i] = f @ pads[i] / f.sum()
    return {'zmp': zmp, 'pads': pads, 'loaded': run['forces'][:n] > 10.0}


def zmp_tracking(run: dict, syn, bm) -> dict:
    """Return the measured ZMP against the programmed one, by MEASURED contact.

    Per tick: the programmed ZMP of the synergy at the tick's phase relative to the anchor's
    sole point N (``syn.zmp - syn.anchor_pos``), and the measured ZMP (CoP of the six pad
    forces, :func:`measured_zmp`) relative to the same foot's N, taken from its pad A at
    (-d1, 0) in the (flat) foot frame.  ``syn`` is the base synergy (one period).  A tick is
    in single support when exactly one foot's pads carry 1 N or more (the forces, not the
    program's phase).  Returns ``error`` (m, NaN without ground force), ``single`` (the
    measured single-support mask), the summary ``median`` / ``p95`` over those ticks, the
    ticks without ground force and ``transducer_valid`` (the share of measured single support
    in which the three pads of the loaded foot carry 10 N or more: the condition of eqs.
    35-39).
    """
    z = measured_zmp(run, bm)
    d1 = float(bm.params.transducers.d1)
    n, T, ns = len(z['zmp']), syn.period, len(syn.t)
    from ..blocks.transducer import measured_support
    ms = measured_support(run['forces'][:n])
    single, valid = ms['single'], ms['valid']
    err = np.full(n, np.nan)
    for k in range(n):
        i = min(int((run['t'][k] % T) / T * ns), ns - 1)
        side = int(syn.anchor[i])
        meas = z['zmp'][k] - (z['pads'][k][3 * side] + np.array([d1, 0.0]))
        err[k] = np.linalg.norm(meas - (syn.zmp[i] - syn.anchor_pos[i])[:2])
    e = err[single & np.isfinite(err)]
    return {'error': err, 'single': single,
            'median': float(np.median(e)) if len(e) else None,
            'p95': float(np.percentile(e, 95)) if len(e) else None,
            'ticks_without_support': int(np.sum(~np.isfinite(err))),
            'transducer_valid': float(np.sum(valid) / max(1, np.sum(single)))}


def zmp_plot(run: dict, syn, bm, folder: Path, window: float = 1.2, panels: int = 6) -> None:
    """Plot the measured ZMP against the prescribed law and the loaded pad triangles.

    One panel per ``window`` metres of the walk (a window that follows the walker, at most
    ``panels`` of them, spread over the run), at equal scale, so that a step is readable.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    z = measured_zmp(run, bm)
    T, ns = syn.period, len(syn.t)
    stride = 2.0 * (syn.anchor_pos[ns // 2] - syn.anchor_pos[0])
    stride[1:] = 0.0
    t = np.asarray(run['t'])
    idx = np.minimum(((t % T) / T * ns).astype(int), ns - 1)
    law = syn.zmp[idx] + np.floor(t / T)[:, None] * stride
    x = z['zmp'][:, 0]
    good = np.isfinite(x)
    x0, x1 = (float(np.nanmin(x)), float(np.nanmax(x))) if good.any() else (0.0, window)
    starts = np.arange(x0, max(x1, x0 + 1e-9), window)
    if len(starts) > panels:
        starts = starts[np.linspace(0, len(starts) - 1, panels).round().astype(int)]
    cols = 2 if len(starts) > 1 else 1
    rows = int(math.ceil(len(starts) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(6.5 * cols, 2.6 * rows), squeeze=False)
    for a, xs in zip(axes.ravel(), starts):
        inside = (law[:, 0] >= xs - 0.3) & (law[:, 0] <= xs + window + 0.3)
        for i in np.nonzero(inside)[0][::max(1, int(inside.sum()) // 40)]:
            for side in (0, 1):
                tri = z['pads'][i, 3 * side:3 * side + 3]
                if z['loaded'][i, 3 * side:3 * side + 3].any():
                    a.fill(tri[:, 0], tri[:, 1], color='tab:blue', alpha=0.05)
        a.plot(law[:, 0], law[:, 1], 'r-', lw=1.5, alpha=0.6, label='prescribed ZMP law')
        a.plot(x, z['zmp'][:, 1], 'k-', lw=0.8, label='measured ZMP (pad forces)')
        a.set_xlim(xs, xs + window)
        sel = (x >= xs) & (x <= xs + window)
        ys = np.concatenate([z['zmp'][sel, 1], law[inside, 1], [-0.15, 0.15]])
        a.set_ylim(float(np.nanmin(ys)) - 0.05, float(np.nanmax(ys)) + 0.05)
        a.set_aspect('equal')
        a.set_xlabel('x [m]')
        a.set_ylabel('y [m]')
        a.grid(alpha=0.3)
    for a in axes.ravel()[len(starts):]:
        a.axis('off')
    axes[0, 0].legend(fontsize=7, loc='upper left')
    fig.suptitle('ZMP against the law and the support triangles A-B-C of the loaded feet '
                 f'({window:g} m per panel)')
    fig.tight_layout()
    fig.savefig(folder / 'zmp_path.png', dpi=100)
    plt.close(fig)


def tracking(run: dict, syn) -> dict:
    """Return the RMS joint error (deg) of a run against the program, per drive.

    ``syn`` is a Synergy or a biped_control.blocks.schedule.GaitSchedule (S, T changed on the way).
    """
    q_ref = syn.evaluate(run['t'])
    if isinstance(q_ref, tuple):
        q_ref = q_ref[0]
    err = np.degrees(run['q'] - q_ref)
    return {'rms_deg': np.sqrt(np.mean(err ** 2, axis=0)), 'q_ref': q_ref}


def run_plots(run: dict, syn, folder: Path) -> None:
    """Draw joint tracking and the psi-theta phase plane of a run into ``folder``."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from ..plant.model import COORDS
    tr = tracking(run, syn)
    fig, ax = plt.subplots(2, 4, figsize=(15, 6), sharex=True)
    for k, a in enumerate(ax.flat):
        a.plot(run['t'], np.degrees(tr['q_ref'][:, k]), 'k--', lw=1, label='program')
        a.plot(run['t'], np.degrees(run['q'][:, k]), 'tab:blue', lw=1, label='plant')
        a.set_title(f"{COORDS[k]} (RMS {tr['rms_deg'][k]:.2f} deg)", fontsize=9)
        a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=7)
    for a in ax[1]:
        a.set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(folder / 'tracking.png', dpi=100)
    plt.close(fig)
    ipsi, ith = COORDS.index('trunk_pitch'), COORDS.index('frontal')
    fig, a = plt.subplots(figsize=(5, 4.5))
    a.plot(np.degrees(syn.phi[:, ith]), np.degrees(syn.phi[:, ipsi]), 'k--', label='nominal')
    a.plot(np.degrees(run['q'][:, ith]), np.degrees(run['q'][:, ipsi]), 'tab:blue', lw=0.8,
           label='run')
    a.set_xlabel('theta [deg]')
    a.set_ylabel('psi [deg]')
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(folder / 'phase_plane.png', dpi=100)
    plt.close(fig)
