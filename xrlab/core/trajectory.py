"""The trajectory type: timestamped 6-DoF poses on a named clock, in a named frame convention.

Units and conventions: timestamps float64 seconds, strictly increasing; positions metres,
``(N, 3)``; orientations unit quaternions ``x y z w`` ``(N, 4)`` giving the body's rotation in
the world (``v_world = R v_body + p``). Arrays are read-only: every operation returns a new
Trajectory, so no function can change its caller's data behind its back (evo's in-place
mutation is a known source of bugs).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from xrlab.core import frames as _frames
from xrlab.core import checks
from xrlab.errors import ArgumentError, XrlabError
from xrlab.core.rotations import (
    matrix_from_quat,
    poses_from_pq,
    quat_angle_between,
    quat_from_matrix,
    quat_multiply,
    quat_slerp,
)

__all__ = ["Trajectory", "QUAT_NORM_TOLERANCE", "REPEATED_TIMESTAMPS_KEY", "FILE_ORDER_KEY", "DROPPED_COLUMNS_KEY",
           "WORLD_SUFFIX", "BODY_SUFFIX", "COVARIANCE_COLUMN"]

#: quaternions whose norm differs from 1 by at most this are renormalised; beyond it, refused
QUAT_NORM_TOLERANCE = 1e-2

#: ``meta`` key that lets a trajectory hold the same pose (and timestamp) twice. The
#: nearest-time association (:mod:`xrlab.core.associate`) is not one-to-one (evo's isn't
#: either): two poses of the shorter trajectory can pick the same pose of the longer one.
REPEATED_TIMESTAMPS_KEY = "allow_repeated_timestamps"

#: ``meta`` key of a trajectory whose poses are in the order of its file, as evo reads them
#: (``time_order="file"`` in :mod:`xrlab.io`, for ``xrlab ape``/``rpe``'s evo semantics): its
#: timestamps may go back. Only the nearest-time association and the metrics take such a
#: trajectory; interpolation refuses it. Nothing else in xrlab builds one.
FILE_ORDER_KEY = "file_order"

#: ``meta`` key listing the per-pose :attr:`Trajectory.columns` an operation could not carry along
#: (a frame change, an interpolation): nothing is dropped without being named
DROPPED_COLUMNS_KEY = "dropped_columns"
#: a per-pose column whose name ends so holds vectors in the trajectory's world frame
#: (``gravity_world``): kept by a change of the body frame, dropped by a change of the world frame
WORLD_SUFFIX = "_world"
#: ... in the body (device) frame (``angular_velocity_body``): kept by a change of the world
#: frame, dropped by a change of the body frame
BODY_SUFFIX = "_body"
#: the per-pose ``(N, 6, 6)`` pose covariance, order ``x y z rx ry rz`` (m², rad²); see
#: :mod:`xrlab.core.consistency` for the frames. Dropped by any transform (xrlab scores it in the
#: estimate's own frame, as OpenVINS' ov_eval does)
COVARIANCE_COLUMN = "covariance"


def readonly_copy(a):
    """A private, C-contiguous, read-only float64 copy of ``a``.

    Always a copy: the containers (:class:`Trajectory`, :class:`~xrlab.io.imu.ImuSeries`...)
    never alias, or freeze, their caller's arrays.
    """
    a = np.array(a, dtype=np.float64, order="C", copy=True)
    a.setflags(write=False)
    return a


#: rows per block in the value checks (bounds their temporaries)
_BLOCK = 1 << 16


def _check_finite(name, label, a):
    """Refuse non-finite values, naming how many rows have one and the first (checked in
    blocks of rows, to bound the temporaries)."""
    n = len(a)
    if all(np.isfinite(a[s:s + _BLOCK]).all() for s in range(0, n, _BLOCK)):
        return
    bad = ~np.isfinite(a).reshape(n, -1).all(axis=1)
    raise XrlabError(
        f"trajectory {name!r}: {int(bad.sum())} non-finite {label} (first at index "
        f"{int(np.argmax(bad))}); drop or interpolate them when reading"
    )


def _unit_quaternions(name, q):
    """``q`` with the rows whose norm is off 1 by more than a few ulp renormalised, the others
    untouched (so that a selection or ``replace()`` never perturbs quaternions that are already
    unit); a norm more than :data:`QUAT_NORM_TOLERANCE` from 1 is refused. In blocks of rows."""
    out = q
    for s in range(0, len(q), _BLOCK):
        block = q[s:s + _BLOCK]
        norms = np.linalg.norm(block, axis=1)
        off = np.abs(norms - 1.0)
        if off.max() > QUAT_NORM_TOLERANCE:
            norms = np.linalg.norm(q, axis=1)
            k = int(np.argmax(np.abs(norms - 1.0)))
            raise XrlabError(
                f"trajectory {name!r}: quaternion {k} has norm {norms[k]:.6g}, more than "
                f"{QUAT_NORM_TOLERANCE} from 1; check the column order (x y z w) and units"
            )
        renorm = off > 4 * np.finfo(float).eps
        if renorm.any():
            if out is q:
                out = np.array(q, dtype=np.float64, order="C", copy=True)
            out[s:s + _BLOCK][renorm] = block[renorm] / norms[renorm, None]
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Timestamped poses of one body.

    Parameters
    ----------
    timestamps : array_like (N,)
        Seconds, float64, strictly increasing, on the clock named in ``meta["clock"]`` if set.
    positions : array_like (N, 3)
        Metres.
    orientations : array_like (N, 4)
        Quaternions ``x y z w``. Norms within ``QUAT_NORM_TOLERANCE`` of 1 are renormalised;
        others raise (a zero or garbage quaternion is a data error, not something to fix).
    name : str
        Label used in tables and plots (e.g. the device id ``"MQ3"``).
    frame : str
        Frame convention, one of :data:`xrlab.core.frames.FRAMES` or ``"unknown"``.
    meta : dict
        Free-form provenance (source file, clock, load report...). Not used by the maths,
        except ``meta["allow_repeated_timestamps"] = True``, set by the nearest-time
        association when it pairs one pose twice, which relaxes the timestamps to
        non-decreasing, and ``meta["file_order"] = True`` (:data:`FILE_ORDER_KEY`), which
        lifts the order check for evo-semantics scoring of an unsorted file.
    columns : dict of str -> array_like, optional
        Per-pose values a format carries beside the pose (Aria MPS ``quality_score`` and
        velocities, a ROS covariance...): each an array whose first dimension is N, float64
        (NaN allowed: "no value"), held read-only like the poses. They travel with the poses
        through every selection (``traj[mask]``, :meth:`take`, :meth:`crop`, :meth:`shifted`,
        :meth:`replace` of equal length). Operations that compute new poses keep what stays
        true and drop the rest, naming it in ``meta["dropped_columns"]``
        (:data:`DROPPED_COLUMNS_KEY`): :meth:`transform` of the world drops the ``*_world``
        columns (:data:`WORLD_SUFFIX`), of the body the ``*_body`` ones (:data:`BODY_SUFFIX`),
        both drop ``covariance`` (:data:`COVARIANCE_COLUMN`); :meth:`in_frame` drops all three
        kinds; :meth:`interpolate` drops every column (an interpolated pose has no recorded
        value). Columns of another name (a score, a state code) are frame-free and kept.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(3) * 0.01
    >>> tr = Trajectory(t, np.zeros((3, 3)), np.tile([0, 0, 0, 1.0], (3, 1)), name="demo")
    >>> len(tr), tr.duration
    (3, 0.02)
    """

    timestamps: np.ndarray
    positions: np.ndarray
    orientations: np.ndarray
    name: str = ""
    frame: str = "unknown"
    meta: dict = field(default_factory=dict)
    columns: dict = field(default_factory=dict)

    def __post_init__(self):
        self._validate(adopted=(), valid=())

    @classmethod
    def _adopt(cls, timestamps, positions, orientations, *, name, frame, meta, adopted, valid, columns=None):
        """Build without copying the arrays named in ``adopted`` ("t", "p", "q", and "c" for the
        columns): arrays this module has just made (a selection or a computation from a valid
        trajectory) or a trajectory's own read-only arrays, which nothing else can write.
        ``valid`` (a subset) names those whose values need no check (poses of a valid trajectory)."""
        self = object.__new__(cls)
        for key, value in (("timestamps", timestamps), ("positions", positions), ("orientations", orientations),
                           ("name", name), ("frame", frame), ("meta", meta), ("columns", columns or {})):
            object.__setattr__(self, key, value)
        self._validate(adopted=adopted, valid=valid)
        return self

    def _validate(self, *, adopted, valid):
        try:
            t = np.asarray(self.timestamps, dtype=np.float64)
            t = t if t.ndim == 1 else t.reshape(-1)
            p = np.asarray(self.positions, dtype=np.float64)
            q = np.asarray(self.orientations, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ArgumentError(f"Trajectory {self.name!r}", "timestamps (N,), positions (N, 3) and orientations "
                                                             f"(N, 4) must be numeric arrays ({exc})") from None
        n = len(t)
        if p.shape != (n, 3):
            raise XrlabError(f"trajectory {self.name!r}: positions must be ({n}, 3), got {p.shape}")
        if q.shape != (n, 4):
            raise XrlabError(f"trajectory {self.name!r}: orientations must be ({n}, 4) x y z w, got {q.shape}")
        for key, label, a in (("t", "timestamps", t), ("p", "positions", p), ("q", "orientations", q)):
            if key not in valid:
                _check_finite(self.name, label, a)
        meta = self.meta or {}
        if n > 1 and not meta.get(FILE_ORDER_KEY):
            # an associated trajectory may hold one pose twice (nearest-time matching is not
            # one-to-one); it says so in meta, and then only non-decreasing time is required
            ok = t[1:] >= t[:-1] if meta.get(REPEATED_TIMESTAMPS_KEY) else t[1:] > t[:-1]
            if not ok.all():
                k = int(np.argmax(~ok))
                raise XrlabError(
                    f"trajectory {self.name!r}: timestamps must be strictly increasing; t[{k}]={t[k]!r} "
                    f">= t[{k + 1}]={t[k + 1]!r} (readers sort and drop duplicates by policy)"
                )
        if "q" not in valid:
            q = _unit_quaternions(self.name, q)
        _frames.handedness(self.frame)  # validates the name
        for key, field_name, a in (("t", "timestamps", t), ("p", "positions", p), ("q", "orientations", q)):
            if key in adopted and a.flags.c_contiguous:
                a.setflags(write=False)
            else:
                a = readonly_copy(a)
            object.__setattr__(self, field_name, a)
        object.__setattr__(self, "meta", dict(meta))
        object.__setattr__(self, "columns", self._checked_columns(n, adopted))

    def _checked_columns(self, n, adopted):
        """The per-pose columns as read-only float64 arrays of first dimension ``n``."""
        cols = self.columns
        if cols is None:
            return {}
        if not isinstance(cols, dict):
            raise ArgumentError(f"Trajectory {self.name!r}: columns", f"must be a dict of name -> per-pose array, "
                                                                     f"got {type(cols).__name__}")
        out = {}
        for key, value in cols.items():
            if not isinstance(key, str) or not key:
                raise ArgumentError(f"Trajectory {self.name!r}: columns", f"names must be non-empty strings, got {key!r}")
            if "c" in adopted and isinstance(value, np.ndarray) and value.dtype == np.float64 \
                    and value.flags.c_contiguous and not value.flags.writeable:
                a = value
            else:
                try:
                    a = readonly_copy(value)
                except (TypeError, ValueError) as exc:
                    raise ArgumentError(f"Trajectory {self.name!r}: column {key!r}", f"must be numeric ({exc})") from None
            if a.ndim == 0 or a.shape[0] != n:
                raise XrlabError(f"trajectory {self.name!r}: column {key!r} has shape {a.shape}; its first dimension "
                                 f"must be the number of poses, {n}")
            out[key] = a
        return out

    def _columns_at(self, index):
        """The columns selected with ``index`` (as the poses are), owning their data."""
        out = {}
        for key, a in self.columns.items():
            c = a.take(index, axis=0) if isinstance(index, np.ndarray) and index.dtype.kind in "iu" else a[index]
            out[key] = c if c.flags.owndata and c.flags.c_contiguous else c.copy()
        return out

    def _meta_dropping(self, names, meta=None):
        """``meta`` (default this trajectory's) with ``names`` added to ``meta["dropped_columns"]``."""
        meta = dict(self.meta if meta is None else meta)
        if names:
            meta[DROPPED_COLUMNS_KEY] = sorted(set(meta.get(DROPPED_COLUMNS_KEY, ())) | set(names))
        return meta

    def _split_columns(self, drop):
        """``(kept, dropped names)`` of the columns, dropping those for which ``drop(name)`` is true."""
        kept = {k: v for k, v in self.columns.items() if not drop(k)}
        return kept, [k for k in self.columns if k not in kept]

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_poses(cls, timestamps, poses, **kw):
        """Build from ``(N, 4, 4)`` homogeneous poses."""
        poses = np.asarray(poses, dtype=np.float64)
        return cls(timestamps, poses[:, :3, 3], quat_from_matrix(poses[:, :3, :3]) if len(poses) else np.zeros((0, 4)), **kw)

    @classmethod
    def from_dataframe(cls, df, *, name="", frame="unknown", meta=None):
        """Build from a DataFrame with columns ``t x y z qx qy qz qw`` (the :meth:`to_dataframe` layout)."""
        cols = ["t", "x", "y", "z", "qx", "qy", "qz", "qw"]
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise XrlabError(f"DataFrame lacks columns {missing}; expected {cols}")
        a = df[cols].to_numpy(dtype=np.float64)
        return cls(a[:, 0], a[:, 1:4], a[:, 4:8], name=name, frame=frame, meta=meta or {})

    def replace(self, **changes):
        """A copy with some fields replaced (``timestamps``, ``positions``, ``name``...).

        The arrays not replaced are shared with this trajectory, not copied (they are
        read-only); replaced ones are copied and checked as in the constructor.
        """
        kw = dict(timestamps=self.timestamps, positions=self.positions, orientations=self.orientations,
                  name=self.name, frame=self.frame, meta=self.meta, columns=self.columns)
        if not set(changes) <= set(kw):
            return Trajectory(**changes)  # the constructor's TypeError names the unknown field
        kw.update(changes)
        own = tuple(key for key, field_name in (("t", "timestamps"), ("p", "positions"), ("q", "orientations"))
                    if kw[field_name] is getattr(self, field_name))
        if "columns" not in changes and self.columns and np.shape(kw["timestamps"])[:1] != (len(self),):
            # a different number of poses: the columns no longer belong to them
            kw["meta"] = self._meta_dropping(self.columns, kw["meta"])
            kw["columns"] = {}
        if kw["columns"] is self.columns:
            own = own + ("c",)
        return Trajectory._adopt(kw.pop("timestamps"), kw.pop("positions"), kw.pop("orientations"), **kw,
                                 adopted=own, valid=own)

    # ---------------------------------------------------------------- basic views
    def __len__(self):
        return len(self.timestamps)

    def __getitem__(self, index):
        """Slice, integer-array or boolean-mask selection (an int gives a 1-pose trajectory)."""
        if isinstance(index, (int, np.integer)):
            n = len(self)
            if not -n <= index < n:
                raise IndexError(f"pose index {index} out of range for {n} poses")
            index = slice(index % n, index % n + 1)
        return self._select(index, self.meta)

    def take(self, indices, *, meta=None):
        """The poses at ``indices`` (integers, in that order; negative ones count from the end),
        as a new Trajectory with ``meta`` (default: this trajectory's).

        Unlike ``traj[indices]`` the selection may repeat poses or go back in time when ``meta``
        says so: its timestamps are checked as in the constructor (strictly increasing;
        non-decreasing with ``meta[REPEATED_TIMESTAMPS_KEY]``; any order with
        ``meta[FILE_ORDER_KEY]``). The poses are not checked again (they were when this
        trajectory was built) and are copied once: ``O(len(indices))`` time and memory; a
        contiguous increasing run of at least half the poses is not copied at all (the result
        shares this trajectory's read-only rows).

        Raises
        ------
        ArgumentError
            Indices that are not a 1-D integer array, or out of range.
        XrlabError
            Timestamps in an order that ``meta`` does not allow.
        """
        idx = np.asarray(indices)
        if idx.ndim != 1 or (idx.dtype.kind not in "iu" and len(idx)):
            raise ArgumentError("indices", f"must be a 1-D array of integers, got {idx.dtype} of shape {idx.shape}")
        meta = self.meta if meta is None else meta
        k = len(idx)
        if 2 * k >= len(self) > 0 and 0 <= idx[0] and int(idx[-1]) - int(idx[0]) == k - 1 < len(self) \
                and (k < 2 or (idx[1:] > idx[:-1]).all()):
            # a contiguous run of most poses: share this trajectory's read-only rows instead of copying
            rows = slice(int(idx[0]), int(idx[0]) + k)
            return Trajectory._adopt(self.timestamps[rows], self.positions[rows], self.orientations[rows],
                                     name=self.name, frame=self.frame, meta=meta, adopted=("t", "p", "q", "c"),
                                     valid=("t", "p", "q"), columns={c: a[rows] for c, a in self.columns.items()})
        return self._select(idx.astype(np.intp, copy=False), meta)

    def _select(self, index, meta):
        try:
            if isinstance(index, np.ndarray) and index.dtype.kind in "iu":  # ndarray.take: ~5x faster on (N, k)
                t, p, q = (a.take(index, axis=0) for a in (self.timestamps, self.positions, self.orientations))
            else:
                t, p, q = self.timestamps[index], self.positions[index], self.orientations[index]
        except (IndexError, TypeError) as exc:
            raise ArgumentError("index", f"a Trajectory takes an int, a slice, an integer array or a boolean "
                                         f"mask of {len(self)}; got {index!r} ({exc})") from None
        # a slice is a view: copy it, so that a short selection never keeps the whole array alive
        t, p, q = (a if a.flags.owndata and a.flags.c_contiguous else a.copy() for a in (t, p, q))
        cols = self._columns_at(index) if self.columns else None
        if cols:
            for c in cols.values():
                c.setflags(write=False)
        return Trajectory._adopt(t, p, q, name=self.name, frame=self.frame, meta=meta,
                                 adopted=("t", "p", "q", "c"), valid=("t", "p", "q"), columns=cols)

    def __repr__(self):
        span = f"{self.timestamps[0]:.3f}..{self.timestamps[-1]:.3f} s" if len(self) else "empty"
        return f"Trajectory({self.name!r}, n={len(self)}, {span}, frame={self.frame!r})"

    @property
    def t(self):
        """Alias of :attr:`timestamps` (s)."""
        return self.timestamps

    @property
    def p(self):
        """Alias of :attr:`positions` (m)."""
        return self.positions

    @property
    def q(self):
        """Alias of :attr:`orientations` (x y z w)."""
        return self.orientations

    @property
    def duration(self):
        """Last minus first timestamp, seconds (0 for fewer than two poses)."""
        return float(self.timestamps[-1] - self.timestamps[0]) if len(self) > 1 else 0.0

    def rotation_matrices(self):
        """``(N, 3, 3)`` body-to-world rotation matrices."""
        return matrix_from_quat(self.orientations)

    def poses(self):
        """``(N, 4, 4)`` homogeneous body-to-world poses."""
        return poses_from_pq(self.positions, self.orientations)

    def to_dataframe(self):
        """A DataFrame with columns ``t x y z qx qy qz qw`` (s, m, unit quaternion)."""
        import pandas as pd

        a = np.column_stack([self.timestamps, self.positions, self.orientations])
        return pd.DataFrame(a, columns=["t", "x", "y", "z", "qx", "qy", "qz", "qw"])

    # ---------------------------------------------------------------- geometry
    def step_lengths(self):
        """``(N-1,)`` distances between consecutive positions, metres."""
        return np.linalg.norm(np.diff(self.positions, axis=0), axis=1)

    def distances(self):
        """``(N,)`` cumulative path length from the first pose, metres (starts at 0)."""
        d = np.zeros(len(self))
        if len(self) > 1:
            np.cumsum(self.step_lengths(), out=d[1:])
        return d

    def path_length(self):
        """Total path length, metres."""
        return float(self.step_lengths().sum()) if len(self) > 1 else 0.0

    def speeds(self):
        """``(N-1,)`` speed of each step ``i -> i+1``, m/s."""
        return self.step_lengths() / np.diff(self.timestamps)

    def angular_speeds(self):
        """``(N-1,)`` rotation rate of each step ``i -> i+1``, rad/s (frame independent)."""
        q = self.orientations
        return quat_angle_between(q[:-1], q[1:]) / np.diff(self.timestamps)

    def transform(self, T, *, right=False, scale=1.0):
        """Apply a rigid (or similarity) transform to every pose.

        ``right=False`` (default): ``T_i' = T @ S(scale) T_i``, i.e. ``p' = R (scale p) + t`` and
        ``R_i' = R R_i`` -- a change of the world frame. ``right=True``: ``T_i' = T_i @ T``, a change
        of the body frame (e.g. from the marker rigid body to the device centre).
        """
        try:
            T = np.asarray(T, dtype=np.float64)
        except (TypeError, ValueError):
            T = np.zeros(0)
        if T.shape != (4, 4) or not np.isfinite(T).all():
            raise ArgumentError("T", f"must be a finite 4x4 homogeneous transform, got shape {T.shape}")
        scale = checks.number(scale, "scale", low=0, low_open=True)
        R, t = T[:3, :3], T[:3, 3]
        world_change = not right
        kept, dropped = self._split_columns(lambda k: k == COVARIANCE_COLUMN
                                            or k.endswith(WORLD_SUFFIX if world_change else BODY_SUFFIX))
        meta = self._meta_dropping(dropped)
        if not len(self):
            return self.replace(meta=meta, columns=kept)
        # orientations are composed as quaternions (R R_i <-> q_T q_i): the same rotations as the
        # matrix product to rounding, ~10x faster than converting N matrices back to quaternions
        qT = quat_from_matrix(R)
        if right:
            if scale != 1.0:
                raise XrlabError("scale applies to world (left) transforms only")
            p = self.positions + np.einsum("nij,j->ni", self.rotation_matrices(), t)
        else:
            p = (self.positions if scale == 1.0 else scale * self.positions) @ R.T  # 1.0 * p is p, bit for bit
            p += t
        # row by row, in blocks that bound the temporaries of the product
        qn = np.empty_like(self.orientations)
        for s in range(0, len(qn), _BLOCK):
            q = self.orientations[s:s + _BLOCK]
            qn[s:s + _BLOCK] = quat_multiply(q, qT) if right else quat_multiply(qT, q)
        np.negative(qn, out=qn, where=qn[:, 3:4] < 0)  # w >= 0, as quat_from_matrix returns
        return Trajectory._adopt(self.timestamps, p, qn, name=self.name, frame=self.frame, meta=meta,
                                 adopted=("t", "p", "q", "c"), valid=("t",), columns=kept)

    def shifted(self, dt):
        """A copy with ``dt`` seconds added to every timestamp."""
        return self.replace(timestamps=self.timestamps + float(dt))

    def in_frame(self, frame):
        """The same motion expressed in another convention (see :mod:`xrlab.core.frames`)."""
        p, R = _frames.convert_pq(self.positions, self.rotation_matrices(), self.frame, frame)
        kept, dropped = self._split_columns(lambda k: k == COVARIANCE_COLUMN or k.endswith((WORLD_SUFFIX, BODY_SUFFIX)))
        return self.replace(positions=p, orientations=quat_from_matrix(R) if len(self) else self.orientations, frame=frame,
                            meta=self._meta_dropping(dropped), columns=kept)

    def crop(self, t_start=None, t_end=None):
        """Poses with ``t_start <= t <= t_end`` (inclusive; None means unbounded)."""
        m = np.ones(len(self), bool)
        if t_start is not None:
            m &= self.timestamps >= t_start
        if t_end is not None:
            m &= self.timestamps <= t_end
        return self[m]

    # ---------------------------------------------------------------- interpolation
    def interpolation_mask(self, times, *, max_gap=None):
        """Which ``times`` (s) can be interpolated: inside ``[t_0, t_N-1]`` and, if ``max_gap``
        (s) is given, between two samples at most ``max_gap`` apart (exact sample times always)."""
        times = np.asarray(times, dtype=np.float64)
        if len(self.timestamps) == 0:
            return np.zeros(times.shape, bool)
        return self._mask_at(times, self._insertion(times), max_gap)

    def _insertion(self, times):
        """``searchsorted(t, times, "left")``: the one search that both :meth:`_mask_at` and
        :meth:`_resample_at` use (computed once per call of :meth:`interpolate`)."""
        if self.meta.get(FILE_ORDER_KEY) and np.any(np.diff(self.timestamps) < 0):
            raise XrlabError(f"trajectory {self.name!r} is in file order with times going back "
                             "(read with time_order='file'): it cannot be interpolated; read it with "
                             "time_order='sort'")
        return np.searchsorted(self.timestamps, times, side="left")

    def _mask_at(self, times, k, max_gap):
        # interpolation_mask for a non-empty trajectory, given k = self._insertion(times)
        t = self.timestamps
        ok = (times >= t[0]) & (times <= t[-1])
        if max_gap is not None and len(t) > 1:
            j = np.clip(k, 1, len(t) - 1)
            exact = t[np.clip(k, 0, len(t) - 1)] == times
            ok &= (t[j] - t[j - 1] <= max_gap) | exact
        return ok

    def _resample_at(self, times, k, meta=None):
        # the poses at valid ``times`` (1-D), given k = self._insertion(times); ``meta`` (default:
        # this trajectory's) goes straight to the result, saving a replace() afterwards
        t = self.timestamps
        meta = self._meta_dropping(self.columns, meta)  # an interpolated pose has no recorded column value
        if len(t) == 1:
            return self.replace(timestamps=times, positions=np.repeat(self.positions, len(times), 0),
                                orientations=np.repeat(self.orientations, len(times), 0), meta=meta, columns={})
        j = np.clip(k, 1, len(t) - 1)
        i = j - 1
        frac = np.clip((times - t[i]) / (t[j] - t[i]), 0.0, 1.0)
        p = self.positions[i] + frac[:, None] * (self.positions[j] - self.positions[i])
        q = quat_slerp(self.orientations[i], self.orientations[j], frac)
        # at a sample time return the sample itself, bit for bit (lerp/slerp are off by an ulp)
        k = np.clip(k, 0, len(t) - 1)
        exact = t[k] == times
        p[exact] = self.positions[k[exact]]
        q[exact] = self.orientations[k[exact]]
        return self.replace(timestamps=times, positions=p, orientations=q, meta=meta, columns={})

    def interpolate(self, times, *, max_gap=None):
        """Poses at ``times`` (s): positions by linear interpolation, orientations by slerp.

        Never extrapolates: every time must lie within the trajectory and, with ``max_gap`` (s),
        not inside a gap between samples longer than that. Use :meth:`interpolation_mask` to
        select valid times first.

        Raises
        ------
        XrlabError
            If any time cannot be interpolated.
        """
        times = np.asarray(times, dtype=np.float64).reshape(-1)
        k = self._insertion(times)
        ok = self._mask_at(times, k, max_gap) if len(self.timestamps) else np.zeros(times.shape, bool)
        if not ok.all():
            k = int(np.argmax(~ok))
            raise XrlabError(
                f"trajectory {self.name!r}: cannot interpolate at t={times[k]!r} ({int((~ok).sum())} of "
                f"{len(times)} times are outside {self.timestamps[0]!r}..{self.timestamps[-1]!r} or in a gap "
                f"> max_gap={max_gap}); select them with interpolation_mask()"
            )
        return self._resample_at(times, k)
