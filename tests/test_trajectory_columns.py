"""Per-pose columns of a Trajectory: carried by every selection, dropped (and named) where a
frame change or an interpolation makes them untrue."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from xrlab.core.associate import associate
from xrlab.core.trajectory import DROPPED_COLUMNS_KEY, Trajectory
from xrlab.errors import ArgumentError, XrlabError


def _traj(n=20, frame="unknown"):
    t = np.arange(n) * 0.1
    rng = np.random.default_rng(0)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1)[:, None]
    cols = {"quality_score": np.arange(n) / n, "gravity_world": np.tile([0, 0, -9.81], (n, 1)),
            "angular_velocity_body": rng.normal(size=(n, 3)), "covariance": np.tile(np.eye(6), (n, 1, 1))}
    return Trajectory(t, rng.normal(size=(n, 3)), q, frame=frame, columns=cols)


@given(idx=st.lists(st.integers(0, 19), min_size=1, max_size=40))
def test_selections_carry_the_columns_row_for_row(idx):
    tr = _traj()
    for sel in (tr.take(np.array(idx), meta={"file_order": True}), tr[np.array(sorted(set(idx)))]):
        rows = np.searchsorted(tr.timestamps, sel.timestamps)
        for k, a in tr.columns.items():
            np.testing.assert_array_equal(sel.columns[k], a[rows])
            assert not sel.columns[k].flags.writeable


def test_slices_crop_shift_and_association_keep_them():
    tr = _traj()
    np.testing.assert_array_equal(tr[3:7].columns["quality_score"], tr.columns["quality_score"][3:7])
    np.testing.assert_array_equal(tr.crop(0.5, 1.0).columns["quality_score"], tr.columns["quality_score"][5:11])
    assert tr.shifted(2.0).columns.keys() == tr.columns.keys()
    np.testing.assert_array_equal(tr.take(np.arange(2, 20)).columns["quality_score"], tr.columns["quality_score"][2:])
    ref = Trajectory(tr.timestamps[::2] + 0.001, tr.positions[::2], tr.orientations[::2])
    _, e = associate(ref, tr, max_diff=0.01)
    np.testing.assert_array_equal(e.columns["quality_score"], tr.columns["quality_score"][::2])


def test_frame_changes_drop_what_they_make_untrue_and_say_so():
    tr = _traj()
    T = np.eye(4)
    T[:3, 3] = 1.0
    w = tr.transform(T)                  # a new world: world vectors and the covariance go
    assert sorted(w.columns) == ["angular_velocity_body", "quality_score"]
    assert w.meta[DROPPED_COLUMNS_KEY] == ["covariance", "gravity_world"]
    b = tr.transform(T, right=True)      # a new body: body vectors and the covariance go
    assert sorted(b.columns) == ["gravity_world", "quality_score"]
    assert b.meta[DROPPED_COLUMNS_KEY] == ["angular_velocity_body", "covariance"]
    c = _traj(frame="unity").in_frame("arkit")
    assert list(c.columns) == ["quality_score"]
    i = tr.interpolate(tr.timestamps[:5] + 0.05)
    assert i.columns == {} and len(i.meta[DROPPED_COLUMNS_KEY]) == 4
    r = tr.replace(timestamps=tr.timestamps[:3], positions=tr.positions[:3], orientations=tr.orientations[:3])
    assert r.columns == {} and DROPPED_COLUMNS_KEY in r.meta
    assert tr.replace(name="x").columns.keys() == tr.columns.keys()


def test_columns_are_private_copies_and_checked():
    q = np.tile([0, 0, 0, 1.0], (3, 1))
    mine = np.array([1.0, 2.0, 3.0])
    tr = Trajectory(np.arange(3.0), np.zeros((3, 3)), q, columns={"s": mine})
    mine[0] = 99.0
    assert tr.columns["s"][0] == 1.0
    with pytest.raises(ValueError):
        tr.columns["s"][0] = 5.0
    with pytest.raises(XrlabError, match="first dimension must be the number of poses, 3"):
        Trajectory(np.arange(3.0), np.zeros((3, 3)), q, columns={"s": np.zeros(4)})
    with pytest.raises(ArgumentError, match="numeric"):
        Trajectory(np.arange(3.0), np.zeros((3, 3)), q, columns={"s": ["a", "b", "c"]})
    with pytest.raises(ArgumentError, match="dict"):
        Trajectory(np.arange(3.0), np.zeros((3, 3)), q, columns=[1, 2, 3])
