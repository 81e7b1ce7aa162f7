"""``aom segment``: mask PNG, overlay, one-line errors on bad input."""

from __future__ import annotations

import argparse

import cv2
import numpy as np
import pytest

from aom_torch.cli import segment_cmd
from aom_torch.core.errors import AomError
from aom_torch.io.images import write_depth, write_rgb
from aom_torch.segmentation.osh import save_osh


def _aom_segment(argv: list[str], capsys) -> tuple[int, str, str]:
    """Run ``aom segment ARGV`` as the console script does (AomError -> one line, status 2)."""
    parser = argparse.ArgumentParser(prog="aom")
    segment_cmd.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["segment"] + argv)
    try:
        rc = int(args.func(args) or 0)
    except AomError as exc:
        print(f"aom segment: error: {exc}", file=__import__("sys").stderr)
        rc = 2
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.fixture()
def files(tmp_path, scene_maker, tiny_osh):
    s = scene_maker(np.random.default_rng(30))
    write_rgb(tmp_path / "rgb.png", s.frame.rgb)
    write_depth(tmp_path / "depth.png", s.frame.depth)
    save_osh(tiny_osh, tmp_path / "osh.npz")
    return tmp_path, s


def test_writes_an_image_sized_255_0_mask_and_an_overlay(files, capsys):
    d, s = files
    box = ",".join(str(v) for v in s.box)
    rc, out, err = _aom_segment(["--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.png"), "--box", box,
                                 "--class", "chair", "--out", str(d / "m.png"), "--osh", str(d / "osh.npz"),
                                 "--overlay", str(d / "o.png")], capsys)
    assert rc == 0, err
    m = cv2.imread(str(d / "m.png"), cv2.IMREAD_UNCHANGED)
    assert m.dtype == np.uint8 and m.shape == s.frame.depth.shape and set(np.unique(m)) <= {0, 255}
    truth = s.object_mask
    assert ((m > 0) & truth).sum() / truth.sum() > 0.8
    o = cv2.imread(str(d / "o.png"))
    assert o.shape == s.frame.rgb.shape
    assert "box pixels foreground" in out and "3D points" in out


@pytest.mark.parametrize("box, message", [
    ("700,10,800,40", r"--box: box .* is empty after clamping to the 160x120 image"),
    ("10,10,11,50", r"is 1x40 px after clamping .* need at least 2x2"),
])
def test_bad_boxes_are_one_line_errors_with_status_2(box, message, files, capsys):
    d, _ = files
    rc, _, err = _aom_segment(["--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.png"), "--box", box,
                               "--class", "chair", "--out", str(d / "m.png"), "--osh", str(d / "osh.npz")], capsys)
    assert rc == 2 and err.count("\n") == 1 and err.startswith("aom segment: error:")
    assert __import__("re").search(message, err), err
    assert not (d / "m.png").exists()


def test_unknown_class_and_missing_output_folder_are_errors(files, capsys):
    d, s = files
    common = ["--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.png"), "--box", "0,0,50,50"]
    rc, _, err = _aom_segment(common + ["--class", "giraffe", "--out", str(d / "m.png")], capsys)
    assert rc == 2 and "unknown class 'giraffe'" in err
    rc, _, err = _aom_segment(common + ["--class", "chair", "--out", str(d / "no" / "m.png")], capsys)
    assert rc == 2 and "folder of the output file does not exist" in err


def test_a_class_without_osh_warns_and_still_writes_a_mask(files, capsys):
    d, s = files
    box = ",".join(str(v) for v in s.box)
    rc, _, err = _aom_segment(["--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.png"), "--box", box,
                               "--class", "sofa", "--out", str(d / "m.png"), "--osh", str(d / "osh.npz")], capsys)
    assert rc == 0 and "warning: no Object Scale Histogram for class 'sofa'" in err
    assert (d / "m.png").is_file()


def test_no_depth_in_the_box_warns_and_still_writes_a_mask(files, capsys):
    d, s = files
    write_depth(d / "depth0.png", np.zeros_like(s.frame.depth))
    box = ",".join(str(v) for v in s.box)
    rc, _, err = _aom_segment(["--rgb", str(d / "rgb.png"), "--depth", str(d / "depth0.png"), "--box", box,
                               "--class", "chair", "--out", str(d / "m.png"), "--osh", str(d / "osh.npz")], capsys)
    assert rc == 0 and "no pixel of the box has depth" in err and (d / "m.png").is_file()


def test_the_aom_console_entry_point_runs_segment(files, capsys):
    main_mod = pytest.importorskip("aom_torch.cli.main")
    try:
        main_mod.build_parser()
    except ImportError as exc:  # another command still being built
        pytest.skip(f"aom parser does not build yet: {exc}")
    d, s = files
    rc = main_mod.main(["segment", "--rgb", str(d / "rgb.png"), "--depth", str(d / "depth.png"), "--box",
                        "700,10,800,40", "--class", "chair", "--out", str(d / "m.png")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("aom segment: error:") and err.count("\n") == 1
