"""Image features: equal to a plain numpy reference; cache; executors (threads, processes, dask)."""

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor

import cv2
import numpy as np
import pandas as pd
import pytest

from xrlab.errors import FeatureError, FormatError
from xrlab.analysis.features import (
    ImageFeatureSettings,
    compute_frame_features,
    frame_features_from_list,
    image_features,
    intensity_features,
    orb_keypoint_count,
    stereo_inliers,
)
from xrlab.analysis.features import extract as _extract

# ---------------------------------------------------------------------------------------------
# numpy reference (independent of OpenCV)


def ref_features(img, ksize=1):
    a = img.astype(np.float64)
    brightness = a.mean()
    contrast = a.std()  # population std
    h, _ = np.histogram(img, bins=256, range=(0, 256))
    p = h[h > 0] / img.size
    entropy = -(p * np.log2(p)).sum()
    # cv2's default border is BORDER_REFLECT_101 == numpy's "reflect"
    pad = np.pad(a, 1, mode="reflect")
    c = pad[1:-1, 1:-1]
    up, down, left, right = pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]
    if ksize == 1:
        lap = up + down + left + right - 4 * c
    else:
        ul, ur, dl, dr = pad[:-2, :-2], pad[:-2, 2:], pad[2:, :-2], pad[2:, 2:]
        lap = 2 * (ul + ur + dl + dr) - 8 * c
    return np.array([brightness, contrast, entropy, lap.var()])


def structured_images():
    rng = np.random.default_rng(3)
    h, w = 48, 64
    yy, xx = np.mgrid[0:h, 0:w]
    imgs = {
        "constant": np.full((h, w), 77, np.uint8),
        "black": np.zeros((h, w), np.uint8),
        "gradient": (xx * 4).astype(np.uint8),
        "checker": (((yy // 4 + xx // 4) % 2) * 255).astype(np.uint8),
        "one_pixel": np.where((yy == 0) & (xx == 0), 255, 0).astype(np.uint8),
        "near_constant": np.where(rng.random((h, w)) < 0.002, 201, 200).astype(np.uint8),
        "odd_size": rng.integers(0, 256, (7, 5), dtype=np.uint8),
        "blurred": cv2.GaussianBlur(rng.integers(0, 256, (h, w), dtype=np.uint8), (0, 0), 2.0),
    }
    for i in range(4):
        imgs[f"random{i}"] = rng.integers(0, 256, (h + i, w + 3 * i), dtype=np.uint8)
    return imgs


@pytest.mark.parametrize("ksize", [1, 3])
def test_intensity_features_equal_numpy_reference(ksize):
    for name, img in structured_images().items():
        got = np.array(intensity_features(img, laplacian_ksize=ksize))
        want = ref_features(img, ksize)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9, err_msg=name)


def test_intensity_features_full_size_frames():
    rng = np.random.default_rng(4)
    for sigma in (0.7, 3.0):
        img = cv2.GaussianBlur(rng.integers(0, 256, (480, 640), dtype=np.uint8), (0, 0), sigma)
        np.testing.assert_allclose(intensity_features(img), ref_features(img), rtol=1e-9, atol=1e-9)


def test_known_values():
    img = np.zeros((4, 4), np.uint8)
    img[:, 2:] = 255
    b, c, e, lap = intensity_features(img)
    assert (b, c, e) == (127.5, 127.5, 1.0)
    assert lap == pytest.approx(32512.5)  # rows are [0, 255, -255, 0] under reflect-101
    assert intensity_features(np.full((5, 5), 9, np.uint8)) == (9.0, 0.0, 0.0, 0.0)


def test_colour_converted_and_bad_types_refused():
    rng = np.random.default_rng(5)
    bgr = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    grey = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    assert intensity_features(bgr) == pytest.approx(intensity_features(grey), rel=1e-12, abs=1e-12)
    with pytest.raises(FeatureError, match="uint8"):
        intensity_features(np.zeros((10, 10), np.uint16))
    with pytest.raises(FeatureError, match="shape"):
        intensity_features(np.zeros((10,), np.uint8))
    with pytest.raises(FeatureError, match="laplacian_ksize"):
        ImageFeatureSettings(laplacian_ksize=5)


def textured(seed=0, shape=(240, 320), sigma=1.5):
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 256, shape, dtype=np.uint8), (0, 0), sigma)


def test_orb_count_equals_bare_opencv():
    orb = cv2.ORB_create(nfeatures=1250, scaleFactor=1.2, nlevels=8, fastThreshold=20)
    orb7 = cv2.ORB_create(nfeatures=1250, scaleFactor=1.2, nlevels=8, fastThreshold=7)
    s = ImageFeatureSettings(orb_min_fast_threshold=7)
    for seed, sigma in [(0, 1.0), (1, 2.5), (2, 6.0)]:
        img = textured(seed, (480, 640), sigma)
        assert orb_keypoint_count(img) == len(orb.detect(img, None))
        row = compute_frame_features(img, settings=s)
        assert row[4] == len(orb.detect(img, None))
        assert row[5] == len(orb7.detect(img, None))
        assert row[5] >= row[4]  # a lower FAST threshold never finds fewer corners here
    assert orb_keypoint_count(np.full((480, 640), 50, np.uint8)) == 0


def test_stereo_inliers_shifted_pair():
    left = textured(7, (240, 320), 1.2)
    right = np.roll(left, -12, axis=1)  # x_right = x_left - 12: disparity +12 px
    n_in, n_kp = stereo_inliers(left, right)
    assert n_kp > 200 and n_in > 0.5 * n_kp
    # the wrong sign of disparity, a vertical shift, or an unrelated image: (almost) nothing passes
    assert stereo_inliers(left, np.roll(left, 12, axis=1))[0] < 0.05 * n_kp
    assert stereo_inliers(left, np.roll(left, 15, axis=0))[0] < 0.05 * n_kp
    assert stereo_inliers(left, textured(8, (240, 320), 1.2))[0] < 0.05 * n_kp


def frames_stack(n=12, shape=(60, 80)):
    return [textured(i, shape, 0.5 + 0.3 * i) for i in range(n)]


def test_image_features_dataframe_and_order():
    imgs = frames_stack()
    t = np.arange(len(imgs)) / 30.0
    df = image_features(imgs, timestamps=t, progress=False)
    assert list(df.columns) == ["t", "Brightness", "Contrast", "Entropy", "Laplacian", "NumberKeyPoints"]
    np.testing.assert_array_equal(df["t"], t)
    want = np.array([compute_frame_features(im) for im in imgs])
    # computed again (in worker processes by default): the same to rounding, not necessarily to the bit
    np.testing.assert_allclose(df.iloc[:, 1:].to_numpy(), want, rtol=1e-12, atol=1e-12)
    # a (N, H, W) stack works the same; orb=False drops the keypoint column
    df2 = image_features(np.stack(imgs), orb=False, progress=False)
    np.testing.assert_allclose(df2.to_numpy(), want[:, :4], rtol=1e-12, atol=1e-12)


def write_frames(tmp_path, imgs, sub="cam0"):
    d = tmp_path / sub
    d.mkdir(exist_ok=True)
    paths = []
    for i, im in enumerate(imgs):
        p = d / f"{i / 30:.6f}.png"
        assert cv2.imwrite(str(p), im)
        paths.append(str(p))
    return paths


def test_paths_equal_arrays_and_errors(tmp_path):
    imgs = frames_stack(6)
    paths = write_frames(tmp_path, imgs)
    a = image_features(imgs, progress=False)
    b = image_features(paths, progress=False)
    assert b["path"].tolist() == paths
    np.testing.assert_allclose(a.to_numpy(float), b.drop(columns="path").to_numpy(float), rtol=1e-12, atol=1e-12)
    bad = paths[:2] + [str(tmp_path / "missing.png")] + paths[2:]
    with pytest.raises(FormatError, match="missing.png"):
        image_features(bad, progress=False)
    (tmp_path / "junk.png").write_bytes(b"not a png")
    res = image_features(paths[:2] + [str(tmp_path / "junk.png")], progress=False, on_error="nan")
    assert res.iloc[:2, 1:].notna().all().all() and res.iloc[2, 1:].isna().all()
    assert [f[0] for f in res.attrs["failed"]] == [2]
    with pytest.raises(FeatureError, match="stereo_pairs"):
        image_features(paths, stereo_pairs=paths[:2], progress=False)
    with pytest.raises(FeatureError, match="timestamps"):
        image_features(paths, timestamps=[0.0], progress=False)


def test_cache_hit_and_invalidation(tmp_path):
    imgs = frames_stack(8)
    paths = write_frames(tmp_path, imgs)
    cache = tmp_path / "cache"
    first = image_features(paths, cache_dir=cache, progress=False)
    assert first.attrs["cache"]["misses"] == 8 and first.attrs["cache"]["hits"] == 0
    again = image_features(paths, cache_dir=cache, progress=False)
    assert again.attrs["cache"] == {**first.attrs["cache"], "hits": 8, "misses": 0}
    pd.testing.assert_frame_equal(first, again)
    # change one frame: only it is recomputed, and its new values are right
    new = textured(99, imgs[3].shape, 3.0)
    cv2.imwrite(paths[3], new)
    st = os.stat(paths[3])
    os.utime(paths[3], ns=(st.st_atime_ns, st.st_mtime_ns + 2_000_000_000))
    third = image_features(paths, cache_dir=cache, progress=False)
    assert third.attrs["cache"]["hits"] == 7 and third.attrs["cache"]["misses"] == 1
    np.testing.assert_allclose(third.iloc[3, 1:].to_numpy(float), compute_frame_features(new), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(third.drop(index=3).to_numpy(), first.drop(index=3).to_numpy())
    # the stale entry was replaced, not kept alongside
    with np.load(third.attrs["cache"]["path"]) as z:
        assert len(z["keys"]) == 8
    # other settings use another file
    other = image_features(paths, cache_dir=cache, orb=False, progress=False)
    assert other.attrs["cache"]["misses"] == 8
    # content keys survive a touch
    image_features(paths, cache_dir=cache, cache_key="content", progress=False)
    os.utime(paths[0], ns=(st.st_atime_ns, st.st_mtime_ns + 9_000_000_000))
    c = image_features(paths, cache_dir=cache, cache_key="content", progress=False)
    assert c.attrs["cache"]["hits"] == 8
    with pytest.raises(FeatureError, match="file paths"):
        image_features(imgs, cache_dir=cache, progress=False)


def test_unwritable_cache_warns_and_still_computes(tmp_path):
    paths = write_frames(tmp_path, frames_stack(3))
    blocker = tmp_path / "not_a_dir"
    blocker.write_text("x")
    with pytest.warns(UserWarning, match="not written"):
        df = image_features(paths, cache_dir=blocker / "cache", progress=False)
    assert df["Brightness"].notna().all()


@pytest.mark.timeout(120)
def test_executors_identical(tmp_path):
    imgs = frames_stack(10, (120, 160))
    paths = write_frames(tmp_path, imgs)
    right = write_frames(tmp_path, [np.roll(im, -5, axis=1) for im in imgs], "cam1")
    base = image_features(paths, stereo_pairs=right, executor="serial", progress=False)
    assert "StereoInliers" in base.columns and (base["StereoInliers"] > 0).any()
    with ThreadPoolExecutor(max_workers=2) as ex:
        thr = image_features(paths, stereo_pairs=right, executor=ex, chunk_size=3, progress=False)
    # spawn: a forked worker can deadlock in OpenCV once this process has run OpenCV's threads
    with ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("spawn")) as ex:
        proc = image_features(paths, stereo_pairs=right, executor=ex, chunk_size=2, progress=False)
    own = image_features(paths, stereo_pairs=right, executor=2, chunk_size=4, progress=False)  # a pool of 2 built here
    pd.testing.assert_frame_equal(base, thr)
    pd.testing.assert_frame_equal(base, proc)
    pd.testing.assert_frame_equal(base, own)


@pytest.mark.timeout(120)
def test_default_process_pool(monkeypatch):
    imgs = frames_stack(10)
    monkeypatch.setattr(_extract, "PARALLEL_MIN_FRAMES", 4)
    if (os.cpu_count() or 1) < 2:
        pytest.skip("the default pool is only used with more than one CPU")
    pooled = image_features(imgs, chunk_size=3, progress=False)  # spawn-based pool of our own
    serial = image_features(imgs, executor="serial", progress=False)
    pd.testing.assert_frame_equal(pooled, serial)


@pytest.mark.timeout(120)
@pytest.mark.parametrize("processes", [False, True])
def test_dask_client_executor(processes):
    import distributed  # pinned in requirements.txt: missing is an error, not a skip
    imgs = frames_stack(8)
    serial = image_features(imgs, executor="serial", progress=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=processes,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        got = image_features(imgs, executor=client.get_executor(), chunk_size=3, progress=False)
    pd.testing.assert_frame_equal(got, serial)


def test_frame_features_from_list(tmp_path, monkeypatch):
    monkeypatch.setenv("XRLAB_CACHE", str(tmp_path / "xrlab-cache"))
    imgs = frames_stack(5, (120, 160))
    left = write_frames(tmp_path, imgs)
    right = write_frames(tmp_path, [np.roll(im, -5, axis=1) for im in imgs], "cam1")
    t = np.arange(5) / 30.0
    # right list: a missing frame (index 2) and a 0.4 ms jitter on the others
    tr = np.delete(t, 2) + 4e-4
    df = frame_features_from_list((t, left), right=(tr, np.delete(right, 2)), progress=False)
    np.testing.assert_array_equal(df["t"], t)
    assert df.attrs["n_unpaired"] == 1
    assert np.isnan(df["StereoInliers"][2]) and df["StereoInliers"].drop(index=2).notna().all()
    assert pd.isna(df["path_right"][2])
    # default cache in xrlab's cache folder, never beside the frames
    assert df.attrs["cache"]["path"].startswith(str(tmp_path / "xrlab-cache" / "features"))
    assert not list(tmp_path.glob("*.xrlab-cache"))
    from xrlab.io import FrameList

    fl = FrameList(t, [os.path.basename(p) for p in left], camera="cam0", files=left)
    df2 = frame_features_from_list(fl, cache_dir=None, progress=False)
    assert df2.attrs["cache"] is None
    np.testing.assert_allclose(df2["Brightness"], df["Brightness"], rtol=1e-12, atol=1e-12)


def test_frame_features_from_camera_list_file(tmp_path, monkeypatch):
    """Through xrlab.io's reader: the collector's stale ./data/cam0/ paths resolve to <dir>/cam0/."""
    from xrlab.io import write_camera_list

    monkeypatch.setenv("XRLAB_CACHE", str(tmp_path / "xrlab-cache"))
    imgs = frames_stack(4)
    t = 1700000000.0 + np.arange(4) / 30.0
    names = write_camera_list(tmp_path / "cam0.csv", t, "cam0")
    (tmp_path / "cam0").mkdir()
    for name, im in zip(names, imgs):
        cv2.imwrite(str(tmp_path / "cam0" / name), im)
    df = frame_features_from_list(tmp_path / "cam0.csv", progress=False)
    np.testing.assert_allclose(df["t"], t, atol=1e-6)
    np.testing.assert_allclose(df.drop(columns=["t", "path"]).to_numpy(float),
                               image_features(imgs, progress=False).to_numpy(float), rtol=1e-12, atol=1e-12)
    assert df.attrs["cache"]["path"].startswith(str(tmp_path / "xrlab-cache" / "features"))
    again = frame_features_from_list(tmp_path / "cam0.csv", progress=False)
    assert again.attrs["cache"]["hits"] == 4
