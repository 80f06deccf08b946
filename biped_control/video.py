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

"""A video of a recorded walk, rendered by MuJoCo off-screen: ``walk.gif`` in the run folder.

The biped is posed at each frame from the recorded base pose and joint angles (the bag's
``base_pose`` and ``joint_states``, :func:`biped_control.recording.read_run`) and seen from
its side by a camera that follows the pelvis.  The OpenGL context is EGL unless ``MUJOCO_GL``
names another backend (``osmesa``, ``glfw``); without one the run says so and goes on.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np


def gl_context(width: int, height: int):
    """Return a current off-screen OpenGL context (MUJOCO_GL, default EGL); raise if none."""
    backend = os.environ.get('MUJOCO_GL', '').lower() or 'egl'
    if backend == 'egl':
        from mujoco.egl import GLContext
    elif backend == 'osmesa':
        from mujoco.osmesa import GLContext
    else:
        from mujoco.glfw import GLContext
    ctx = GLContext(width, height)
    ctx.make_current()
    return ctx


def render_frames(run: dict, bm, fps: float = 20.0, width: int = 320,
                  height: int = 240) -> list[np.ndarray]:
    """Return RGB frames (height x width x 3, uint8) of a run at ``fps`` of its sim time."""
    import mujoco
    n = min(len(run['t']), len(run['base']))
    if n == 0:
        return []
    t = np.asarray(run['t'][:n])
    picks = np.searchsorted(t, np.arange(t[0], t[-1] + 1e-9, 1.0 / fps))
    ctx = gl_context(width, height)
    try:
        m, d = bm.model, mujoco.MjData(bm.model)
        scene = mujoco.MjvScene(m, maxgeom=2000)
        con = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_100)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.distance, cam.azimuth, cam.elevation = 3.2, 90.0, -12.0   # from the walker's left
        opt, pert = mujoco.MjvOption(), mujoco.MjvPerturb()
        viewport = mujoco.MjrRect(0, 0, width, height)
        rgb = np.empty((height, width, 3), dtype=np.uint8)
        base = m.jnt_bodyid[0]                                 # the pelvis (free joint)
        frames = []
        for i in np.minimum(picks, n - 1):
            d.qpos[:7] = run['base'][i]
            bm.set_coords(d.qpos, run['q'][i])
            mujoco.mj_kinematics(m, d)
            cam.lookat[:] = [d.xpos[base][0], d.xpos[base][1], 0.8]
            mujoco.mjv_updateScene(m, d, opt, pert, cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
            mujoco.mjr_render(viewport, scene, con)
            mujoco.mjr_readPixels(rgb, None, viewport, con)
            frames.append(np.flipud(rgb).copy())
        con.free()
        return frames
    finally:
        ctx.free()


def write_video(run: dict, bm, folder: Path, log=print, fps: float = 20.0) -> Path | None:
    """Write ``walk.gif`` of a run into ``folder``; return its path, None without a GL context."""
    from PIL import Image
    try:
        frames = render_frames(run, bm, fps)
    except Exception as exc:       # no EGL/OSMesa/display, or no OpenGL bindings: say so
        log(f'  no video: no OpenGL context for off-screen rendering ({exc})')
        return None
    if not frames:
        return None
    path = Path(folder) / 'walk.gif'
    images = [Image.fromarray(f) for f in frames]
    images[0].save(path, save_all=True, append_images=images[1:], loop=0,
                   duration=int(round(1000 / fps)))
    log(f'  video: {path} ({len(frames)} frames, {1 / fps:g} s of sim time each)')
    return path
