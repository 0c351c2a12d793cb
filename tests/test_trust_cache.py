"""No code runs from a cache: a pickle that would write a marker file, planted wherever xrlab
keeps or kept caches (the old ``<root>/.xrlab-cache/study-*.pkl`` names, ``*.xrlab-cache``
feature folders, every entry of the new cache folder), is never executed by
``load_or_score``, ``xrlab study`` or feature extraction; the poisoned entries are recomputed."""

import hashlib
import json
import os
import pickle
import shutil

import cv2
import numpy as np
import pandas as pd
import pytest

from xrlab.analysis import study
from xrlab.cli import main
from xrlab.analysis.features import frame_features_from_list, image_features
from xrlab.analysis.features.image import ImageFeatureSettings
from xrlab.io import write_camera_list
from _close import assert_nested_close


class _Boom:
    """Unpickling this object opens (creates) the marker file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _old_key(ways, kinds, keep_errors):
    """The file-name key of the pickle cache xrlab used to keep in <root>/.xrlab-cache/."""
    return hashlib.sha256(repr((tuple(ways), tuple(kinds), tuple(keep_errors))).encode()).hexdigest()[:16]


def _poison(path, marker, kind):
    path.parent.mkdir(parents=True, exist_ok=True)
    if kind == "pickle":
        path.write_bytes(pickle.dumps(_Boom(marker)))
    else:  # a real npz whose members are pickled objects (np.savez pickles object arrays)
        np.savez(path, __meta__=np.array([_Boom(marker)], dtype=object),
                 keys=np.array([_Boom(marker)], dtype=object), stamp=np.array([_Boom(marker)], dtype=object))
        if path.suffix != ".npz":  # np.savez appended .npz
            os.replace(str(path) + ".npz", path)


def _frames(root, n=4):
    """A camera list of n PNG frames under root/cam0.csv."""
    rng = np.random.default_rng(0)
    t = 1700000000.0 + np.arange(n) / 30.0
    names = write_camera_list(root / "cam0.csv", t, "cam0")
    (root / "cam0").mkdir()
    for name in names:
        cv2.imwrite(str(root / "cam0" / name), rng.integers(0, 256, (48, 64), dtype=np.uint8))
    return root / "cam0.csv"


def _run_everything(root, camera_list, capsys):
    res = study.load_or_score(root, executor="serial", progress=False)
    capsys.readouterr()
    assert main(["study", str(root), "--json", "--jobs", "serial"]) == 0
    doc = json.loads(capsys.readouterr().out)
    feats = frame_features_from_list(camera_list, progress=False, executor="serial")
    old_dir = root / ".xrlab-cache" / "frames" / "S1_Rotation_Featurerich_50"  # notebook 08's folder
    with pytest.warns(UserWarning, match="unreadable feature cache"):
        explicit = image_features(list(feats["path"]), cache_dir=old_dir, progress=False, executor="serial")
    return res, doc, feats, explicit


@pytest.mark.filterwarnings("ignore:ignoring unreadable feature cache")  # the poisoned entries, said and rebuilt
def test_planted_pickles_never_run(small_dataset, tmp_path, monkeypatch, capsys):
    root = tmp_path / "data"
    shutil.copytree(small_dataset, root)
    where = tmp_path / "cache"
    monkeypatch.setenv("XRLAB_CACHE", str(where))
    marker = tmp_path / "MARKER"
    control = tmp_path / "CONTROL"
    pickle.loads(pickle.dumps(_Boom(control)))  # the poison works when unpickled
    assert control.exists()
    camera_list = _frames(root / "S1_Rotation_Featurerich_50" / "data0" / "sensor" / "extra")

    # where xrlab kept caches before: the exact old names, and the feature folders beside the data
    old = root / ".xrlab-cache"
    planted = [old / f"study-{_old_key(w, ('scenario',), k)}.pkl"
               for w in (("authors", "sound"), ("authors",), ("sound",)) for k in (("authors",), ())]
    planted.append(old / "study-anything.pkl")
    settings_key = ImageFeatureSettings().with_(orb=True, stereo=False).key()
    for folder in (camera_list.parent / "cam0.csv.xrlab-cache", camera_list.parent / "cam0.xrlab-cache",
                   old / "frames" / "S1_Rotation_Featurerich_50"):
        planted.append(folder / f"image-features-{settings_key}.npz")
    for i, p in enumerate(planted):
        _poison(p, marker, "pickle" if i % 2 else "npz")

    first = _run_everything(root, camera_list, capsys)
    assert not marker.exists()
    assert first[0].log.attrs["cache"]["status"] == "miss"

    # the new cache folder: poison every entry xrlab just wrote, under its exact name
    entries = [p for p in where.rglob("*") if p.is_file()]
    assert {p.parent.name for p in entries} >= {"study", "calibration"} and any(
        p.parent.parent.name == "features" for p in entries)
    for i, p in enumerate(entries + planted):  # the old places again too (the explicit folder was rewritten)
        _poison(p, marker, "pickle" if i % 2 else "npz")

    res, doc, feats, explicit = _run_everything(root, camera_list, capsys)
    assert not marker.exists()
    assert res.log.attrs["cache"]["status"] == "miss"
    assert res.log.attrs["cache"]["reason"].startswith("unreadable entry")
    # the same results as before the poisoning
    pd.testing.assert_frame_equal(res.scores, first[0].scores)
    assert_nested_close(doc, first[1])  # recomputed: to rounding
    pd.testing.assert_frame_equal(feats, first[2])
    assert feats.attrs["cache"]["reason"].startswith("unreadable entry")
    pd.testing.assert_frame_equal(explicit, first[3])
    # the old pickles were left alone (never opened, never deleted)
    assert all(p.exists() for p in planted[:7])
