"""The furnished mocap room of paper §4.2, as textured planar quads (Vicon world, metres).

Layout: a 6 m x 6 m room (walls at x, y = +-3, 2.7 m high), a whiteboard on the x = +3 wall,
a sofa against the y = +3 wall, a table at (1.2, 0) (the inspect target stands on it) with a
coffee machine, and a chair. Two visual conditions:

``featurerich``  a brick pattern projected on all four walls, a block-pattern carpet on the
                 sofa, a book and the coffee machine on a wooden table, the whiteboard's side
                 with drawings facing the room.
``featureless``  projectors off (plain walls, dimmer), solid sofa, white tablecloth, the blank
                 side of the whiteboard.

The floor (grey foam mats with seams) and the ceiling are the same in both. Each quad has a
*texture kind*; :data:`FEATURE_DENSITY` gives the trackable features per m^2 of each kind (and
per metre of edge), used by :mod:`xrlab.sim.features` to model what a headset's cameras see,
and :func:`texture` draws the kind as an 8-bit image for :mod:`xrlab.sim.render`.
"""

from __future__ import annotations

from dataclasses import dataclass
import zlib
from functools import lru_cache

import numpy as np

__all__ = ["ENVIRONMENTS", "Quad", "room", "texture", "feature_points", "FEATURE_DENSITY"]

ENVIRONMENTS = ("featurerich", "featureless")
ROOM_HALF = 3.0
ROOM_HEIGHT = 2.7

#: trackable features per m^2 of each texture kind (edges add EDGE_DENSITY per metre)
FEATURE_DENSITY = {
    "brick": 40.0, "wall": 0.3, "floor": 6.0, "ceiling": 0.3, "sofa": 1.5, "carpet": 35.0,
    "whiteboard_drawn": 45.0, "whiteboard_blank": 0.5, "table_wood": 30.0, "cloth": 0.8,
    "machine": 25.0, "chair": 3.0,
}
EDGE_DENSITY = 4.0
#: brightness of each kind, 0..1 reflectance times illumination (projectors light the walls)
BRIGHTNESS = {
    "brick": 0.62, "wall": 0.42, "floor": 0.38, "ceiling": 0.30, "sofa": 0.22, "carpet": 0.50,
    "whiteboard_drawn": 0.78, "whiteboard_blank": 0.80, "table_wood": 0.48, "cloth": 0.82,
    "machine": 0.35, "chair": 0.28,
}
PX_PER_M = 160.0  # texture resolution


@dataclass(frozen=True)
class Quad:
    """A planar rectangle ``origin + u * eu + v * ev`` (u, v in [0, 1]); normal ``eu x ev``
    points to the side it is seen from."""

    name: str
    origin: tuple
    eu: tuple
    ev: tuple
    kind: str
    two_sided: bool = False

    @property
    def corners(self):
        o, u, v = (np.asarray(x, float) for x in (self.origin, self.eu, self.ev))
        return np.array([o, o + u, o + u + v, o + v])

    @property
    def normal(self):
        n = np.cross(self.eu, self.ev)
        return n / np.linalg.norm(n)

    @property
    def size(self):
        return float(np.linalg.norm(self.eu)), float(np.linalg.norm(self.ev))


def _box(name, lo, hi, kinds, skip=()):
    """Outward-facing quads of an axis-aligned box; ``kinds`` maps face -> texture kind."""
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    faces = {
        "top": ((x0, y0, z1), (x1 - x0, 0, 0), (0, y1 - y0, 0)),
        "xmin": ((x0, y1, z0), (0, y0 - y1, 0), (0, 0, z1 - z0)),
        "xmax": ((x1, y0, z0), (0, y1 - y0, 0), (0, 0, z1 - z0)),
        "ymin": ((x0, y0, z0), (x1 - x0, 0, 0), (0, 0, z1 - z0)),
        "ymax": ((x1, y1, z0), (x0 - x1, 0, 0), (0, 0, z1 - z0)),
    }
    return [Quad(f"{name}_{f}", o, u, v, kinds.get(f, kinds["default"])) for f, (o, u, v) in faces.items()
            if f not in skip]


@lru_cache(maxsize=4)
def room(env):
    """The quads of the room in condition ``env`` (``"featurerich"`` or ``"featureless"``)."""
    if env not in ENVIRONMENTS:
        raise ValueError(f"unknown environment {env!r}; known: {ENVIRONMENTS}")
    rich = env == "featurerich"
    h, H = ROOM_HALF, ROOM_HEIGHT
    wall = "brick" if rich else "wall"
    q = [
        Quad("wall_xp", (h, h, 0), (0, -2 * h, 0), (0, 0, H), wall),
        Quad("wall_xm", (-h, -h, 0), (0, 2 * h, 0), (0, 0, H), wall),
        Quad("wall_yp", (-h, h, 0), (2 * h, 0, 0), (0, 0, H), wall),
        Quad("wall_ym", (h, -h, 0), (-2 * h, 0, 0), (0, 0, H), wall),
        Quad("floor", (-h, -h, 0), (2 * h, 0, 0), (0, 2 * h, 0), "floor"),
        Quad("ceiling", (-h, h, H), (2 * h, 0, 0), (0, -2 * h, 0), "ceiling"),
        Quad("whiteboard", (h - 0.03, 0.9, 0.8), (0, -1.8, 0), (0, 0, 1.2),
             "whiteboard_drawn" if rich else "whiteboard_blank"),
    ]
    # sofa against the y = +3 wall: base (seat) and backrest
    seat = "carpet" if rich else "sofa"
    q += _box("sofa_base", (-0.5, 2.1, 0.0), (1.5, 2.75, 0.45), {"top": seat, "default": "sofa"}, skip=("ymax",))
    q += _box("sofa_back", (-0.5, 2.75, 0.0), (1.5, 3.0, 0.85), {"default": "sofa"}, skip=("ymax",))
    # table (top and hanging cloth / apron), coffee machine when feature-rich
    top = "table_wood" if rich else "cloth"
    q += _box("table", (0.8, -0.45, 0.45), (1.6, 0.45, 0.75), {"default": top})
    if rich:
        q += _box("machine", (1.25, 0.1, 0.75), (1.5, 0.3, 1.1), {"default": "machine"})
    q += _box("chair", (2.0, -1.3, 0.0), (2.45, -0.85, 0.45), {"default": "chair"})
    q += _box("chair_back", (2.4, -1.3, 0.45), (2.45, -0.85, 0.95), {"default": "chair"})
    return tuple(q)


@lru_cache(maxsize=4)
def feature_points(env, per_m2=1.5, seed=7):
    """Sample points standing for the trackable features of the room.

    Returns
    -------
    points : (P, 3) m
    weights : (P,) features represented by each point
    normals : (P, 3) unit normal of the surface each point lies on (visible from its front)
    """
    rng = np.random.default_rng(seed)
    pts, wts, nrm = [], [], []
    for quad in room(env):
        a, b = quad.size
        area = a * b
        n_area = max(2, int(np.ceil(area * per_m2)))
        uv = rng.uniform(0, 1, (n_area, 2))
        o, eu, ev = (np.asarray(x, float) for x in (quad.origin, quad.eu, quad.ev))
        pts.append(o + uv[:, :1] * eu + uv[:, 1:] * ev)
        wts.append(np.full(n_area, FEATURE_DENSITY[quad.kind] * area / n_area))
        nrm.append(np.tile(quad.normal, (n_area, 1)))
        # edges (corners and silhouettes are trackable even on blank surfaces)
        perim = 2 * (a + b)
        n_edge = max(4, int(np.ceil(perim * 0.5)))
        s = rng.uniform(0, perim, n_edge)
        c = quad.corners
        seg = np.array([a, b, a, b])
        cum = np.concatenate([[0], np.cumsum(seg)])
        k = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, 3)
        f = (s - cum[k]) / seg[k]
        pts.append(c[k] + f[:, None] * (c[(k + 1) % 4] - c[k]))
        wts.append(np.full(n_edge, EDGE_DENSITY * perim / n_edge))
        nrm.append(np.tile(quad.normal, (n_edge, 1)))
    return np.vstack(pts), np.concatenate(wts), np.vstack(nrm)


# ------------------------------------------------------------------------- textures
def _value_noise(rng, h, w, cell):
    """Smooth noise in [-1, 1]: a coarse random grid upsampled bicubically."""
    import cv2

    gh, gw = max(2, h // cell + 2), max(2, w // cell + 2)
    g = rng.uniform(-1, 1, (gh, gw)).astype(np.float32)
    return cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)


@lru_cache(maxsize=64)
def texture(kind, w_m, h_m, seed=0):
    """The texture of a quad of ``kind`` and size ``w_m x h_m`` m as a float32 image in [0, 1]
    (rows from the quad's ``v = 0`` edge; ``PX_PER_M`` pixels per metre)."""
    import cv2

    key = f"{kind}:{w_m:.3f}:{h_m:.3f}:{seed}".encode()
    rng = np.random.default_rng(zlib.crc32(key))  # not hash(): that differs between processes
    W = max(8, int(round(w_m * PX_PER_M)))
    Hh = max(8, int(round(h_m * PX_PER_M)))
    base = BRIGHTNESS[kind]
    img = np.full((Hh, W), base, np.float32)
    if kind == "brick":
        bw, bh, mortar = 0.25, 0.085, 0.012
        yy, xx = np.mgrid[0:Hh, 0:W] / PX_PER_M
        row = np.floor(yy / bh).astype(int)
        xs = xx + (row % 2) * bw / 2
        col = np.floor(xs / bw).astype(int)
        brick_val = rng.uniform(0.55, 1.15, (row.max() + 2, col.max() + 2)).astype(np.float32)
        img = base * brick_val[row, col]
        is_mortar = ((yy % bh) < mortar) | ((xs % bw) < mortar)
        img = np.where(is_mortar, base * 0.35, img).astype(np.float32)
        img *= 1 + 0.08 * _value_noise(rng, Hh, W, 6)
    elif kind == "carpet":
        blk = 0.08
        yy, xx = np.mgrid[0:Hh, 0:W] / PX_PER_M
        c = (np.floor(xx / blk) + np.floor(yy / blk)).astype(int) % 3
        img = (base * np.array([0.5, 1.0, 1.5], np.float32)[c]).astype(np.float32)
    elif kind == "whiteboard_drawn":
        for _ in range(40):
            p0 = (int(rng.uniform(0, W)), int(rng.uniform(0, Hh)))
            p1 = (int(p0[0] + rng.normal(0, 40)), int(p0[1] + rng.normal(0, 40)))
            if rng.uniform() < 0.5:
                cv2.line(img, p0, p1, float(rng.uniform(0.05, 0.3)), 2)
            else:
                cv2.circle(img, p0, int(rng.uniform(5, 30)), float(rng.uniform(0.05, 0.3)), 2)
        cv2.rectangle(img, (0, 0), (W - 1, Hh - 1), 0.3, 3)
    elif kind == "whiteboard_blank":
        cv2.rectangle(img, (0, 0), (W - 1, Hh - 1), 0.3, 3)
    elif kind == "table_wood":
        yy, xx = np.mgrid[0:Hh, 0:W].astype(np.float32)
        img = base * (1 + 0.15 * np.sin(xx / 3.0 + 4 * _value_noise(rng, Hh, W, 20)))
        # a book and a few objects
        cv2.rectangle(img, (int(0.1 * W), int(0.2 * Hh)), (int(0.4 * W), int(0.6 * Hh)), 0.15, -1)
        txt = np.zeros((Hh, W), np.uint8)
        cv2.putText(txt, "XR", (int(0.15 * W), int(0.45 * Hh)), cv2.FONT_HERSHEY_SIMPLEX, 0.8, 255, 2)
        img = np.where(txt > 0, 0.9, img).astype(np.float32)
    elif kind == "machine":
        img *= 1 + 0.3 * (_value_noise(rng, Hh, W, 4) > 0.3)
        cv2.circle(img, (W // 2, Hh // 3), max(2, W // 6), 0.8, 2)
    elif kind == "floor":
        img *= 1 + 0.12 * _value_noise(rng, Hh, W, 3)
        tile = int(0.6 * PX_PER_M)
        img[::tile, :] *= 0.6
        img[:, ::tile] *= 0.6
    elif kind in ("wall", "ceiling", "cloth", "sofa", "chair"):
        img *= 1 + 0.03 * _value_noise(rng, Hh, W, 40)
    img = np.clip(img, 0, 1).astype(np.float32)
    img.setflags(write=False)
    return img
