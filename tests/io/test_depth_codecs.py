"""Metric depth of the real frames equals Open3D's converters within 1 mm on valid pixels.

References (Open3D, ``cpp/open3d/geometry/RGBDImageFactory.cpp``):
``RGBDImage.create_from_nyu_format`` / ``create_from_sun_format`` (both truncate at 7 m;
NYU rounds to whole mm), ``create_from_tum_format`` (scale 5000, truncates at 4 m) and
``create_from_color_and_depth`` (scale 1000 here, truncates at 3 m by default). Those
functions byte-swap / rotate the depth ``Image`` they are given in place, so each gets a
fresh copy.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest

from aom_torch.core.errors import InputError
from aom_torch.core.types import CameraIntrinsics
from aom_torch.io.depth_codecs import decode_nyu_depth, decode_sun_depth, load_nyu_frame, load_sun_frame
from aom_torch.io.images import read_rgb, write_rgb
from aom_torch.io.redwood import RedwoodSequence
from aom_torch.io.tum import TumSequence

TOL = 1e-3  # metres


def read_nyu_pgm(filename: Path) -> np.ndarray:
    """Open3D tutorial's NYU reader (``rgbd_nyu.py``): 16-bit PGM, big-endian by its header."""
    buffer = filename.read_bytes()
    header, width, height, _ = re.search(
        rb"(^P5\s(?:\s*#.*[\r\n])*(\d+)\s(?:\s*#.*[\r\n])*(\d+)\s(?:\s*#.*[\r\n])*(\d+)\s(?:\s*#.*[\r\n]\s)*)",
        buffer).groups()
    img = np.frombuffer(buffer, dtype=">u2", count=int(width) * int(height), offset=len(header))
    return img.reshape(int(height), int(width)).astype(np.uint16)


def compare(ours: np.ndarray, ref: np.ndarray) -> tuple[float, int, int]:
    """Max |difference| on pixels valid in both, number of such pixels, validity disagreements."""
    ref = np.asarray(ref)
    both = (ours > 0) & (ref > 0)
    diff = float(np.abs(ours[both].astype(np.float64) - ref[both]).max()) if both.any() else 0.0
    return diff, int(both.sum()), int(((ours > 0) != (ref > 0)).sum())


def test_nyu_frame_matches_open3d_create_from_nyu_format(real_dir):
    color, depth = real_dir / "single" / "NYU_color.ppm", real_dir / "single" / "NYU_depth.pgm"
    frame = load_nyu_frame(color, depth)
    raw = read_nyu_pgm(depth)
    col = o3d.geometry.Image(np.ascontiguousarray(cv2.cvtColor(cv2.imread(str(color)), cv2.COLOR_BGR2RGB)))
    ref = o3d.geometry.RGBDImage.create_from_nyu_format(col, o3d.geometry.Image(raw.copy()),
                                                        convert_rgb_to_intensity=False)
    diff, n, disagree = compare(frame.depth, ref.depth)
    assert n > 200_000 and diff <= TOL
    assert diff <= 0.0005 + 1e-6  # Open3D rounds to whole millimetres
    assert disagree == 0
    assert frame.intrinsics == CameraIntrinsics.kinect_default() and np.array_equal(frame.T_world_cam, np.eye(4))
    np.testing.assert_array_equal(frame.rgb, np.asarray(ref.color))


def test_sun_frame_matches_open3d_create_from_sun_format(real_dir):
    color, depth = real_dir / "single" / "SUN_color.jpg", real_dir / "single" / "SUN_depth.png"
    frame = load_sun_frame(color, depth)
    ref = o3d.geometry.RGBDImage.create_from_sun_format(o3d.io.read_image(str(color)), o3d.io.read_image(str(depth)),
                                                        convert_rgb_to_intensity=False)
    diff, n, disagree = compare(frame.depth, ref.depth)
    assert n > 200_000 and diff <= TOL and disagree == 0
    assert frame.depth.max() <= 7.0
    full = decode_sun_depth(cv2.imread(str(depth), cv2.IMREAD_UNCHANGED), max_depth=None)
    assert full.max() > 7.0  # this frame has far pixels; the default cut removes them, as Open3D


def test_redwood_frames_match_open3d_create_from_color_and_depth(real_dir):
    seq = RedwoodSequence(real_dir / "redwood")
    for i, frame in zip(range(len(seq)), seq):
        info = seq.frame_info(i)
        for trunc in (3.0, 1e6):  # Open3D's default cut, and none
            ref = o3d.geometry.RGBDImage.create_from_color_and_depth(
                o3d.io.read_image(str(info.color)), o3d.io.read_image(str(info.depth)), depth_scale=1000.0,
                depth_trunc=trunc, convert_rgb_to_intensity=False)
            diff, n, disagree = compare(frame.depth, ref.depth)
            assert n > 100_000 and diff <= TOL
            if trunc > 100:
                assert disagree == 0


def test_tum_decoding_matches_open3d_create_from_tum_format(tmp_path, real_dir):
    """The Redwood frames laid out as a TUM folder (depth PNGs unchanged, read at 1/5000 m)."""
    root = tmp_path / "tum"
    (root / "rgb").mkdir(parents=True)
    (root / "depth").mkdir()
    rgb_lines, depth_lines = ["# color images\n"], ["# depth maps\n"]
    for k in range(5):
        t = 1305031102.0 + k / 30.0
        write_rgb(root / "rgb" / f"{t:.6f}.png", read_rgb(real_dir / "redwood" / "color" / f"{k:05d}.jpg"))
        shutil.copy(real_dir / "redwood" / "depth" / f"{k:05d}.png", root / "depth" / f"{t + 0.004:.6f}.png")
        rgb_lines.append(f"{t:.6f} rgb/{t:.6f}.png\n")
        depth_lines.append(f"{t + 0.004:.6f} depth/{t + 0.004:.6f}.png\n")
    (root / "rgb.txt").write_text("".join(rgb_lines))
    (root / "depth.txt").write_text("".join(depth_lines))
    seq = TumSequence(root)
    assert len(seq) == 5
    for i in range(5):
        info = seq.frame_info(i)
        ref = o3d.geometry.RGBDImage.create_from_tum_format(
            o3d.io.read_image(str(root / info.rgb.filename)), o3d.io.read_image(str(root / info.depth.filename)),
            convert_rgb_to_intensity=False)
        frame = seq[i]
        diff, n, disagree = compare(frame.depth, ref.depth)
        assert n > 100_000 and diff <= TOL and disagree == 0  # all depths < 4 m here: same validity
        np.testing.assert_array_equal(frame.rgb, np.asarray(ref.color))


# ----------------------------------------------------------------------------- decoders by hand


def test_nyu_decoder_known_values():
    kinect = np.array([[2047, 1024, 742, 1092, 0]], dtype=np.uint16)
    raw = kinect.byteswap()  # as stored in the PGM
    got = decode_nyu_depth(raw, max_depth=None)
    expect = 351.3 / (1092.5 - kinect.astype(np.float64))
    expect[expect <= 0] = 0
    np.testing.assert_allclose(got, expect.astype(np.float32), rtol=1e-7)
    assert got[0, 0] == 0 and got[0, 3] == pytest.approx(702.6, rel=1e-6)
    assert decode_nyu_depth(raw)[0, 3] == 0  # beyond the default 7 m: invalid
    assert raw[0, 0] == np.uint16(2047).byteswap()  # input untouched


def test_sun_decoder_rotates_right_by_three_bits():
    mm = np.array([[0, 1, 1500, 7000, 7001, 65535]], dtype=np.uint16)
    raw = ((mm.astype(np.uint32) << 3) | (mm.astype(np.uint32) >> 13)).astype(np.uint16)  # rotate left by 3
    np.testing.assert_allclose(decode_sun_depth(raw, max_depth=None), mm / 1000.0, rtol=1e-7)
    np.testing.assert_allclose(decode_sun_depth(raw), [[0, 0.001, 1.5, 7.0, 0, 0]], rtol=1e-7)


@pytest.mark.parametrize("decode", [decode_nyu_depth, decode_sun_depth])
def test_decoders_reject_non_uint16(decode):
    with pytest.raises(InputError, match="uint16"):
        decode(np.zeros((2, 2), np.uint8))


def test_eight_bit_depth_file_is_rejected(tmp_path, real_dir):
    p = tmp_path / "d.png"
    cv2.imwrite(str(p), np.zeros((480, 640), np.uint8))
    with pytest.raises(InputError, match=re.escape(str(p)) + ": depth image must be 16-bit"):
        load_sun_frame(real_dir / "single" / "SUN_color.jpg", p)
