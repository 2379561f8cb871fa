"""Offscreen grey + depth rendering of the head camera in one pass (FACTS.md, MuJoCo rendering).

`mjr_render` then `mjr_readPixels(rgb, depth, ...)` yields both modalities from one pass (about 8-9 ms
at 320x240 on the software renderer, against two passes for `mujoco.Renderer`). The depth buffer is
turned into z-depth in millimetres like a Kinect-style sensor: 0 = no reading outside [near, far].
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mdarqn_cli.constants import HEIGHT, WIDTH  # noqa: E402


class GreyDepthRenderer:
    """Renders one camera of `model` into grey uint8[240,320] and depth uint16[240,320] (mm).

    The GL context belongs to the thread that made it (FACTS.md): render and close from that thread.
    """

    def __init__(self, model: mujoco.MjModel, camera: str, near_mm: int, far_mm: int) -> None:
        self.model = model
        self.near_mm, self.far_mm = int(near_mm), int(far_mm)
        self._gl = mujoco.GLContext(WIDTH, HEIGHT)
        self._gl.make_current()
        self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        self._scn = mujoco.MjvScene(model, maxgeom=400)
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION,
                     mujoco.mjtRndFlag.mjRND_SKYBOX):
            self._scn.flags[flag] = 0
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        self._rect = mujoco.MjrRect(0, 0, WIDTH, HEIGHT)
        self._rgb = np.empty((HEIGHT, WIDTH, 3), dtype=np.uint8)
        self._zbuf = np.empty((HEIGHT, WIDTH), dtype=np.float32)
        extent = float(model.stat.extent)
        self._znear = float(model.vis.map.znear) * extent
        self._zfar = float(model.vis.map.zfar) * extent
        self._closed = False

    def render(self, data: mujoco.MjData, gray_out: np.ndarray, depth_out: np.ndarray) -> None:
        """Render the current `data` (kinematics and camlight already computed) into the given arrays."""
        self._gl.make_current()
        # Another context created or freed in this process otherwise leaves the next frame black (FACTS.md).
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        mujoco.mjr_render(self._rect, self._scn, self._con)
        mujoco.mjr_readPixels(self._rgb, self._zbuf, self._rect, self._con)
        rgb = self._rgb[::-1]
        # ITU-R 601 luma in integer arithmetic: 77 + 150 + 29 = 256.
        luma = (rgb[..., 0].astype(np.uint16) * 77 + rgb[..., 1].astype(np.uint16) * 150
                + rgb[..., 2].astype(np.uint16) * 29) >> 8
        gray_out[...] = luma
        depth_out[...] = self.depth_mm(self._zbuf[::-1])

    def segment(self, data: mujoco.MjData, hide_groups: tuple[int, ...] = ()) -> np.ndarray:
        """Geom id per pixel (int32[240,320], -1 = nothing) of the current `data`: a segmentation pass
        (each geom drawn in a colour that encodes its index in the scene), for calibration only. Geoms of
        `hide_groups` are left out of this pass (what they covered shows)."""
        self._gl.make_current()
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        opt = self._opt
        if hide_groups:
            opt = mujoco.MjvOption()
            for g in hide_groups:
                opt.geomgroup[g] = 0
        mujoco.mjv_updateScene(self.model, data, opt, self._pert, self._cam,
                               mujoco.mjtCatBit.mjCAT_ALL, self._scn)
        flags = (mujoco.mjtRndFlag.mjRND_SEGMENT, mujoco.mjtRndFlag.mjRND_IDCOLOR)
        for f in flags:
            self._scn.flags[f] = 1
        try:
            mujoco.mjr_render(self._rect, self._scn, self._con)
            mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        finally:
            for f in flags:
                self._scn.flags[f] = 0
        rgb = self._rgb[::-1].astype(np.int64)
        seg = rgb[..., 0] + rgb[..., 1] * 256 + rgb[..., 2] * 65536 - 1
        lut = np.full(self._scn.ngeom + 1, -1, dtype=np.int32)
        for i in range(self._scn.ngeom):
            g = self._scn.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lut[i] = g.objid
        seg = np.where((seg >= 0) & (seg < self._scn.ngeom), seg, self._scn.ngeom)
        return lut[seg]

    def depth_mm(self, zbuf: np.ndarray) -> np.ndarray:
        """Depth-buffer values in [0, 1] to z-depth millimetres; 0 outside the sensor's [near, far]."""
        n, f = self._znear, self._zfar
        z_m = n * f / (f - zbuf.astype(np.float64) * (f - n))
        mm = np.rint(z_m * 1000.0)
        mm[(mm < self.near_mm) | (mm > self.far_mm)] = 0
        return mm.astype(np.uint16)

    def close(self) -> None:
        """Free the GL resources with their own context current (FACTS.md)."""
        if self._closed:
            return
        self._closed = True
        self._gl.make_current()
        self._con.free()
        self._gl.free()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 (interpreter shutdown: the GL library may be gone)
            pass
