"""A fast planar-texture renderer for the RealSense D435i infrared cameras.

Every quad of the room (:mod:`xrlab.sim.scene`) is drawn with one ``cv2.warpPerspective`` of
its texture through the homography ``H = K R^T [e_u / W | e_v / H | o - c]`` (texture pixel ->
image pixel), restricted to the bounding box of the quad's image, clipped against the near
plane and masked with its projected polygon; quads are painted far to near (the room is convex,
the furniture is drawn on top). Then the camera: auto-exposure (exposure time chasing a target
mean level with a lag, capped at the collector's ``AUTO_EXPOSURE_LIMIT`` 5000 us, then analogue
gain), motion blur (a box along the image flow of the camera's rotation, ``f omega exposure``
pixels: horizontal extent from yaw, vertical from pitch), vignetting, shot and read noise, 8-bit quantisation.

Illumination: in the feature-rich condition four projectors light the walls (brick pattern);
in the featureless condition they are off and the room is dimmer (``ILLUMINATION``), so
auto-exposure lengthens the exposure and the blur grows.

``Renderer(env, scale=1)`` renders 640 x 480 frames; ``scale=0.25`` renders 160 x 120 with the
intrinsics scaled (the cheap model used for per-frame image features when full frames are not
rendered).
"""

from __future__ import annotations

import cv2
import numpy as np

from xrlab.sim.rig import REALSENSE
from xrlab.sim.scene import room, texture

__all__ = ["Renderer", "CameraState", "ILLUMINATION", "EXPOSURE_LIMIT_US", "FULL_WELL_E", "READ_NOISE_DN", "noise_variance"]

ILLUMINATION = {"featurerich": 1.0, "featureless": 0.55}
EXPOSURE_LIMIT_US = 5000.0
#: digital level per unit radiance per microsecond of exposure at unit gain
_SENSITIVITY = 0.30 / 1000.0
_TARGET = 0.45  # auto-exposure target mean (fraction of full scale)
#: electrons at full scale (shot noise) and read noise in DN at unit gain
FULL_WELL_E = 4000.0
READ_NOISE_DN = 1.2
_NEAR = 0.05


class CameraState:
    """Auto-exposure state carried from frame to frame (exposure in us, analogue gain >= 1)."""

    def __init__(self, exposure_us=1500.0, gain=1.0):
        self.exposure_us = float(exposure_us)
        self.gain = float(gain)

    def update(self, mean_level, rate=0.35):
        """Move exposure x gain toward the target mean with a lag (``rate`` of the log error per frame)."""
        total = self.exposure_us * self.gain
        total *= (_TARGET / max(mean_level, 1e-3)) ** rate
        total = float(np.clip(total, 20.0, EXPOSURE_LIMIT_US * 16.0))
        self.exposure_us = min(total, EXPOSURE_LIMIT_US)
        self.gain = max(1.0, total / EXPOSURE_LIMIT_US)


class Renderer:
    """Render the room from a camera pose.

    Parameters
    ----------
    env : str
        ``"featurerich"`` or ``"featureless"``.
    scale : float
        Image scale relative to 640 x 480 (intrinsics scaled with it).
    """

    def __init__(self, env, scale=1.0):
        rs = REALSENSE
        self.env = env
        self.scale = float(scale)
        self.w = int(round(rs["width"] * scale))
        self.h = int(round(rs["height"] * scale))
        s = scale
        self.K = np.array([[rs["fx"] * s, 0, (rs["cx"] + 0.5) * s - 0.5],
                           [0, rs["fy"] * s, (rs["cy"] + 0.5) * s - 0.5], [0, 0, 1.0]])
        self.illum = ILLUMINATION[env]
        quads = room(env)
        # texture resolution: ~2 texels per image pixel at 1.5 m, never above the stored texture
        tex_scale = min(1.0, max(0.125, scale * 2.0))
        self._quads = []
        for qd in quads:
            w_m, h_m = qd.size
            tex = texture(qd.kind, w_m, h_m)
            if tex_scale < 1.0:
                tex = cv2.resize(tex, (max(4, int(tex.shape[1] * tex_scale)), max(4, int(tex.shape[0] * tex_scale))),
                                 interpolation=cv2.INTER_AREA)
            lit = qd.name.startswith("wall") or qd.name == "whiteboard"
            gain = self.illum if lit else (0.8 + 0.2 * self.illum)
            corners = qd.corners
            self._quads.append(dict(
                name=qd.name, o=np.asarray(qd.origin, float), eu=np.asarray(qd.eu, float), ev=np.asarray(qd.ev, float),
                n=qd.normal, corners=corners, centre=corners.mean(axis=0), tex=(tex * gain).astype(np.float32),
                furniture=not (qd.name.startswith("wall") or qd.name in ("floor", "ceiling"))))
        yy, xx = np.mgrid[0:self.h, 0:self.w].astype(np.float32)
        r2 = ((xx - self.w / 2) / (self.w / 2)) ** 2 + ((yy - self.h / 2) / (self.w / 2)) ** 2
        self._vignette = (1.0 - 0.25 * r2).astype(np.float32)

    # ------------------------------------------------------------------ geometry
    def _arrays(self):
        if not hasattr(self, "_A"):
            Q = self._quads
            self._A = dict(
                o=np.array([q["o"] for q in Q]), n=np.array([q["n"] for q in Q]),
                corners=np.array([q["corners"] for q in Q]), centre=np.array([q["centre"] for q in Q]),
                furniture=np.array([q["furniture"] for q in Q]),
                M=np.array([np.column_stack([q["eu"] / q["tex"].shape[1], q["ev"] / q["tex"].shape[0], q["o"]])
                            for q in Q]))
        return self._A

    def radiance(self, T_WC):
        """Noise-free scene radiance (float32, ~0..1) seen from camera pose ``T_WC`` (4x4, RealSense
        axes: x right, y down, z forward)."""
        R, c = T_WC[:3, :3], T_WC[:3, 3]
        A = self._arrays()
        img = np.zeros((self.h, self.w), np.float32)
        facing = np.einsum("qk,qk->q", c - A["o"], A["n"]) > 1e-6
        Xc = (A["corners"] - c) @ R  # (Q, 4, 3) camera coordinates
        z = Xc[..., 2]
        front = z.max(axis=1) >= _NEAR
        cand = np.flatnonzero(facing & front)
        full = z.min(axis=1) >= _NEAR
        uvw = Xc @ self.K.T
        uv = uvw[..., :2] / np.where(np.abs(uvw[..., 2:3]) < 1e-9, 1e-9, uvw[..., 2:3])
        # furniture far to near after the (convex, non-overlapping) enclosure
        dist = np.linalg.norm(A["centre"] - c, axis=1)
        cand = cand[np.lexsort((-dist[cand], A["furniture"][cand]))]
        KR = self.K @ R.T
        Mc = A["M"].copy()
        Mc[:, :, 2] -= c
        H_all = KR @ Mc
        for k in cand:
            if full[k]:
                pu = uv[k]
            else:
                poly = _clip_near(Xc[k])
                if len(poly) < 3:
                    continue
                pw = poly @ self.K.T
                pu = pw[:, :2] / pw[:, 2:3]
            x0, y0 = np.floor(pu.min(axis=0))
            x1, y1 = np.ceil(pu.max(axis=0))
            if x1 < 0 or y1 < 0 or x0 > self.w - 1 or y0 > self.h - 1:
                continue
            x0, y0 = int(max(x0, 0)), int(max(y0, 0))
            x1, y1 = int(min(x1, self.w - 1)), int(min(y1, self.h - 1))
            if (x1 - x0) * (y1 - y0) < 2:
                continue  # sub-pixel sliver
            W, Hh = x1 - x0 + 1, y1 - y0 + 1
            Hr = H_all[k].copy()
            Hr[0] -= x0 * Hr[2]
            Hr[1] -= y0 * Hr[2]
            warped = cv2.warpPerspective(self._quads[k]["tex"], Hr, (W, Hh), flags=cv2.INTER_LINEAR,
                                         borderMode=cv2.BORDER_REPLICATE)
            mask = np.zeros((Hh, W), np.uint8)
            pts = np.round((pu - (x0, y0)) * 16).astype(np.int32)
            cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=4)
            cv2.copyTo(warped, mask, img[y0:y1 + 1, x0:x1 + 1])
        return img

    # ------------------------------------------------------------------ camera
    def expose(self, L, state, omega_cam, rng, *, read_noise=READ_NOISE_DN, update_state=True):
        """Turn radiance ``L`` into an 8-bit frame with the camera ``state`` (its auto-exposure
        updated in place unless ``update_state`` is False).

        ``omega_cam`` (3,) is the camera's angular velocity in its own frame, rad/s.
        """
        e = state.exposure_us
        level = L * (e * state.gain * _SENSITIVITY) * self._vignette
        # motion blur from the rotation: image flow ~ f * (omega_y, -omega_x) px/s
        fx = self.K[0, 0]
        flow = np.array([fx * omega_cam[1], -fx * omega_cam[0]]) * e * 1e-6
        length = float(np.hypot(*flow))
        if length > 0.7:
            level = _line_blur(level, flow, length)
        mean = float(level.mean())
        # shot noise (full well FULL_WELL_E at full scale), read noise in DN at unit gain
        dn = level * 255.0
        shot = np.sqrt(np.maximum(dn, 0) * (255.0 / FULL_WELL_E) * state.gain)
        noise = rng.standard_normal(dn.shape, dtype=np.float32) * np.sqrt(shot ** 2 + (read_noise * state.gain) ** 2)
        if self.scale < 1:
            noise *= self.scale  # a downsampled frame averages 1/scale^2 pixels
        img = np.clip(dn + noise, 0, 255).round().astype(np.uint8)
        if update_state:
            state.update(mean)
        return img, {"exposure_us": e, "gain": state.gain, "blur_px": length / max(self.scale, 1e-9)}


def noise_variance(level_dn, gain, read_noise=READ_NOISE_DN):
    """Pixel noise variance (DN^2) of :meth:`Renderer.expose` at mean level ``level_dn`` and analogue
    ``gain``: shot noise plus read noise, before quantisation, at full resolution."""
    return level_dn * (255.0 / FULL_WELL_E) * gain + (read_noise * gain) ** 2


def _clip_near(X):
    """Clip a polygon (K, 3) in camera coordinates against ``z >= _NEAR`` (Sutherland-Hodgman)."""
    out = []
    n = len(X)
    for i in range(n):
        a, b = X[i], X[(i + 1) % n]
        ina, inb = a[2] >= _NEAR, b[2] >= _NEAR
        if ina:
            out.append(a)
        if ina != inb:
            f = (_NEAR - a[2]) / (b[2] - a[2])
            out.append(a + f * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


def _line_blur(img, flow, length):
    """Motion blur along the image flow, approximated by a separable box (horizontal then
    vertical extent of the flow): exact for pure yaw or pitch, a rectangle for diagonal flow."""
    kx = min(41, max(1, int(round(abs(flow[0])))))
    ky = min(41, max(1, int(round(abs(flow[1])))))
    if kx == 1 and ky == 1:
        return img
    return cv2.blur(img, (kx, ky), borderType=cv2.BORDER_REFLECT)
