"""Azure Kinect code as far as a machine without a Kinect (and without a GPU) allows: colour
conversions, depth-to-colour alignment against libk4a's own geometry, the calibration's
intrinsics, and the error paths of live capture and MKV playback."""

from __future__ import annotations

import time

import numpy as np
import pytest

from capture_support import kinect_calibration_json
from ites_agent.capture.kinect import (
    COLOR_BGRA32,
    COLOR_MJPG,
    COLOR_NV12,
    COLOR_YUY2,
    DepthToColor,
    KinectPlayback,
    KinectSource,
    color_to_bgr,
    intrinsics_from_calibration,
)
from ites_agent.errors import DeviceNotFound, MediaError

pyk4a = pytest.importorskip("pyk4a", reason="pyk4a (pyk4a-bundle) is not installed")


@pytest.fixture(scope="module")
def calibration():
    from pyk4a import ColorResolution, DepthMode
    from pyk4a.calibration import Calibration

    return Calibration.from_raw(kinect_calibration_json(), DepthMode.NFOV_UNBINNED,
                                ColorResolution.RES_720P)


@pytest.fixture(scope="module")
def picture():
    """A colour test picture (gradients and a block), 64x48 BGR."""
    y, x = np.mgrid[0:48, 0:64]
    img = np.stack([x * 4, y * 5, (x + y) * 2], axis=2).astype(np.uint8)
    img[10:30, 20:40] = (30, 200, 90)
    return img


def test_bgra_becomes_bgr(picture):
    import cv2

    bgra = cv2.cvtColor(picture, cv2.COLOR_BGR2BGRA)
    assert np.array_equal(color_to_bgr(bgra, COLOR_BGRA32), picture)


def test_mjpg_bytes_decode(picture):
    import cv2

    ok, jpeg = cv2.imencode(".jpg", picture, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    out = color_to_bgr(jpeg.ravel(), COLOR_MJPG)
    assert out.shape == picture.shape
    assert np.abs(out.astype(int) - picture).mean() < 4


def test_nv12_and_yuy2_buffers_convert(picture):
    import cv2

    yuv = cv2.cvtColor(picture, cv2.COLOR_BGR2YUV_I420)  # planar 4:2:0
    h, w = picture.shape[:2]
    y_plane = yuv[:h]
    u = yuv[h : h + h // 4].reshape(h // 2, w // 2)
    v = yuv[h + h // 4 :].reshape(h // 2, w // 2)
    nv12 = np.concatenate([y_plane, np.stack([u, v], axis=2).reshape(h // 2, w)])
    out = color_to_bgr(nv12.ravel(), COLOR_NV12, (w, h))
    assert out.shape == picture.shape and np.abs(out.astype(int) - picture).mean() < 8
    yuy2 = np.empty((h, w, 2), np.uint8)  # Y U Y V: luma, and chroma shared by pixel pairs
    yuy2[:, :, 0] = y_plane
    yuy2[:, 0::2, 1] = np.repeat(u, 2, axis=0)
    yuy2[:, 1::2, 1] = np.repeat(v, 2, axis=0)
    out = color_to_bgr(yuy2.ravel(), COLOR_YUY2, (w, h))
    assert out.shape == picture.shape and np.abs(out.astype(int) - picture).mean() < 8


def test_unknown_colour_format_is_refused(picture):
    with pytest.raises(ValueError, match="unknown Kinect colour format"):
        color_to_bgr(picture, 42)


def test_calibration_gives_the_colour_intrinsics(calibration):
    k = intrinsics_from_calibration(calibration, 1280, 720)
    assert k.source == "kinect" and (k.width, k.height) == (1280, 720)
    assert k.fx == pytest.approx(0.4686 * 1280, rel=1e-3)
    assert len(k.distortion) == 8 and k.distortion[0] == pytest.approx(0.5)


def test_cpu_alignment_agrees_with_libk4a_geometry(calibration):
    """Depth pixels mapped to colour by `DepthToColor` land where libk4a's own (CPU) unproject /
    transform / project functions put them, distortion included."""
    from pyk4a.calibration import CalibrationType

    reg = DepthToColor.from_calibration(calibration, (640, 576), (1280, 720))
    rng = np.random.default_rng(0)
    errors = []
    for _ in range(100):
        u, v, d = int(rng.uniform(120, 520)), int(rng.uniform(120, 456)), rng.uniform(500, 3000)
        try:
            point = calibration.convert_2d_to_3d((float(u), float(v)), d, CalibrationType.DEPTH,
                                                 CalibrationType.COLOR)
            expected = calibration.convert_3d_to_2d(point, CalibrationType.COLOR)
        except ValueError:  # outside the lens model's valid area
            continue
        got = reg.project(np.array([[u, v]]), np.array([d]))[0]
        errors.append(np.hypot(*(np.array(expected) - got)))
    assert len(errors) > 50
    assert max(errors) < 0.1  # pixels


def test_aligned_depth_image_keeps_the_nearest_surface(calibration):
    reg = DepthToColor.from_calibration(calibration, (640, 576), (1280, 720))
    depth = np.full((576, 640), 1500, np.uint16)
    depth[250:330, 280:360] = 700  # a box in front of a wall
    depth[0:40, :] = 0  # no reading
    t = time.perf_counter()
    out = reg(depth)
    elapsed = time.perf_counter() - t
    assert out.shape == (720, 1280) and out.dtype == np.uint16
    covered = out > 0
    assert covered.mean() > 0.5
    values = out[covered]
    # the box or the wall, seen from the tilted colour camera (its z differs by up to ~10 %)
    box_or_wall = ((values > 600) & (values < 800)) | ((values > 1350) & (values < 1650))
    assert box_or_wall.all()
    kinds = pyk4a.calibration.CalibrationType
    point = calibration.convert_2d_to_3d((320.0, 290.0), 700.0, kinds.DEPTH, kinds.COLOR)
    u, v = (int(round(c)) for c in calibration.convert_3d_to_2d(point, kinds.COLOR))
    box = out[v - 5 : v + 5, u - 5 : u + 5].astype(int)
    assert np.all(np.abs(box - point[2]) < 10)  # the box hides the wall behind it
    assert elapsed < 2.0


def test_no_kinect_is_refused_within_seconds():
    t = time.perf_counter()
    with pytest.raises(DeviceNotFound, match="no Azure Kinect 0: pyk4a connected_device_count"):
        KinectSource(0).open()
    assert time.perf_counter() - t < 5.0


def test_playback_of_a_missing_file_is_a_media_error(tmp_path):
    with pytest.raises(MediaError, match="file not found"):
        KinectPlayback(tmp_path / "rec.mkv").open()


def test_playback_of_a_file_that_is_no_matroska(tmp_path):
    path = tmp_path / "rec.mkv"
    path.write_bytes(b"not a recording at all" * 100)
    with pytest.raises(MediaError, match="not an Azure Kinect recording"):
        KinectPlayback(path).open()


def test_playback_of_a_matroska_that_is_no_kinect_recording(tmp_path):
    """Our own recorder writes Matroska too: libk4arecord opens it but finds no Kinect COLOR
    track; playback refuses it in one line, and `make_source` plays it as a plain video."""
    from capture_support import SIZE, square_frame
    from ites_agent.capture.base import FramePacket, Intrinsics
    from ites_agent.capture.recorder import Recorder

    with Recorder(tmp_path, fps=30, frame_size=SIZE, has_audio=False,
                  intrinsics=Intrinsics(width=SIZE[0], height=SIZE[1], fx=100.0, fy=100.0, cx=80.0, cy=48.0)) as rec:
        for i in range(5):
            rec.write(FramePacket(i, i / 30, square_frame(i)))
    with pytest.raises(MediaError, match="not an Azure Kinect recording with colour") as err:
        KinectPlayback(tmp_path / "color.mkv").open()
    assert "\n" not in str(err.value)
    from ites_agent.capture import make_source
    from ites_agent.capture.files import FileSource

    assert isinstance(make_source(str(tmp_path / "color.mkv")), FileSource)
