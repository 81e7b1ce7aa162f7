"""Sensor faults in a sequence (issue 10): each fault has a documented behaviour, checked here on a
small simulated sequence against the clean run of the same frames.

Documented in :func:`aom_torch.mapping.pipeline.build_map`: unreadable frames are skipped and
counted (``strict`` raises); non-increasing timestamps are skipped; a pose jump is skipped until
``mapping.pose_jump_reset`` frames agree; all-zero depth or black / saturated RGB maps no
detections; NaN / inf depth pixels are invalid; detections of frames that do not exist are
ignored with a warning.
"""

from __future__ import annotations

import dataclasses
import shutil
import warnings

import numpy as np
import pytest

from aom_torch.config import load_config
from aom_torch.core.errors import InputError
from aom_torch.core.types import Frame
from aom_torch.io.detections import DetectionIndex
from aom_torch.io.tum import TumSequence
from aom_torch.mapping.mapper import Mapper
from aom_torch.mapping.pipeline import build_map, make_segmenter

N = 16  # frames of the fault_seq fixture (conftest.py)


@pytest.fixture(scope="module")
def seq_dir(fault_seq):
    return fault_seq


@pytest.fixture(scope="module")
def cfg():
    c = load_config()
    c.mapping.modeling_period = 3
    return c


@pytest.fixture(scope="module")
def clean(seq_dir):
    seq = TumSequence(seq_dir)
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, k.width, k.height)
    return [seq[i] for i in range(len(seq))], index


def run(frames, index, cfg):
    mapper, stats = build_map(frames, lambda f: index.for_timestamp(f.timestamp), make_segmenter("box", cfg), cfg,
                              mapper=Mapper(cfg), progress=False)
    return mapper, stats


def centres(mapper):
    return sorted((o.class_name, tuple(np.round(o.model.box.center, 3))) for o in mapper.amap.objects if o.modeled)


@pytest.fixture(scope="module")
def baseline(clean, cfg):
    frames, index = clean
    mapper, stats = run(frames, index, cfg)
    assert stats.observations > 0 and centres(mapper), "the clean sequence maps no object"
    return mapper, stats


def with_detections(frames, index):
    return [i for i, f in enumerate(frames) if index.for_timestamp(f.timestamp)]


def test_all_zero_depth_frames_map_no_detections(clean, cfg, baseline):
    frames, index = clean
    hit = with_detections(frames, index)[2:5]
    bad = [dataclasses.replace(f, depth=np.zeros_like(f.depth)) if i in hit else f for i, f in enumerate(frames)]
    mapper, stats = run(bad, index, cfg)
    assert stats.no_depth == len(hit)
    assert stats.observations < baseline[1].observations
    assert all(np.isfinite(o.model.points).all() for o in mapper.amap.objects if o.modeled)


def test_nan_and_inf_depth_pixels_are_invalid_not_points(clean, cfg, baseline):
    frames, index = clean
    rng = np.random.default_rng(0)
    bad = []
    for f in frames:
        d = f.depth.copy()
        m = rng.random(d.shape)
        d[m < 0.05] = np.nan
        d[(m >= 0.05) & (m < 0.1)] = np.inf
        d[(m >= 0.1) & (m < 0.12)] = -1.0
        bad.append(Frame(f.rgb, d, f.intrinsics, f.T_world_cam, f.timestamp, f.index, f.name))
    assert all(np.isfinite(f.depth).all() and f.depth.min() >= 0 for f in bad)
    mapper, stats = run(bad, index, cfg)
    assert stats.observations > 0
    for o in mapper.amap.objects:
        assert np.isfinite(o.model.points).all()
    # the same objects are found (a tenth of the pixels less changes boxes by little)
    got = {c for c, _ in centres(mapper)}
    assert got == {c for c, _ in centres(baseline[0])}


@pytest.mark.parametrize("value", [0, 255])
def test_black_or_saturated_rgb_frames_map_no_detections(clean, cfg, value):
    frames, index = clean
    hit = with_detections(frames, index)[:3]
    bad = [dataclasses.replace(f, rgb=np.full_like(f.rgb, value)) if i in hit else f for i, f in enumerate(frames)]
    _, stats = run(bad, index, cfg)
    assert stats.bad_rgb == len(hit)


def test_a_pose_that_jumps_is_skipped_and_leaves_no_object_behind(clean, cfg):
    frames, index = clean
    j = with_detections(frames, index)[4]
    bad = list(frames)
    T = frames[j].T_world_cam.copy()
    T[:3, 3] += [10.0, 0.0, 0.0]
    bad[j] = dataclasses.replace(frames[j], T_world_cam=T)
    mapper, stats = run(bad, index, cfg)
    assert stats.pose_jumps == 1
    without, _ = run(frames[:j] + frames[j + 1:], index, cfg)
    assert centres(mapper) == centres(without)  # exactly as if the frame had not been there


def test_a_lasting_jump_is_taken_as_a_relocalisation(clean, cfg):
    frames, index = clean
    bad = list(frames)
    for i in range(6, N):
        T = frames[i].T_world_cam.copy()
        T[:3, 3] += [10.0, 0.0, 0.0]
        bad[i] = dataclasses.replace(frames[i], T_world_cam=T)
    _, stats = run(bad, index, cfg)
    assert stats.pose_jumps == cfg.mapping.pose_jump_reset - 1


def test_duplicated_and_reversed_frame_stamps_in_the_pipeline_are_skipped(clean, cfg):
    frames, index = clean
    bad = list(frames[:8]) + [frames[7], frames[5]] + list(frames[8:])
    _, stats = run(bad, index, cfg)
    assert stats.out_of_order == 2 and stats.frames == N + 2


def test_duplicated_or_reversed_stamps_in_rgb_txt(seq_dir, tmp_path):
    d = tmp_path / "s"
    shutil.copytree(seq_dir, d)
    lines = (d / "rgb.txt").read_text().splitlines()
    data = [i for i, ln in enumerate(lines) if ln and not ln.startswith("#")]
    lines.insert(data[5] + 1, lines[data[5]])            # duplicated stamp
    lines.insert(data[9] + 2, lines[data[2]])            # a stamp from the past
    (d / "rgb.txt").write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"rgb\.txt:\d+: timestamps must increase"):
        TumSequence(d)
    with pytest.warns(UserWarning, match=r"2 line\(s\) with a timestamp that does not increase"):
        seq = TumSequence(d, skip_disordered=True)
    assert len(seq) == N and np.all(np.diff(seq.timestamps) > 0)


def test_detections_of_frames_that_do_not_exist_are_ignored_with_a_warning(seq_dir, tmp_path):
    seq = TumSequence(seq_dir)
    det = tmp_path / "d.jsonl"
    lines = (seq_dir / "detections.jsonl").read_text().splitlines()
    extra = '{"timestamp": 99999.0, "class": "chair", "box": [1, 1, 20, 20], "score": 0.9}'
    det.write_text("\n".join(lines + [extra]) + "\n")
    with pytest.warns(UserWarning, match="1 detection"):
        index = DetectionIndex.from_file(det, seq.timestamps, 160, 120)
    assert index.num_unmatched == 1 and index.num_matched == sum(1 for ln in lines if ln.strip())


def test_a_truncated_png_mid_sequence_is_skipped_and_counted_or_fatal_when_strict(seq_dir, tmp_path, cfg):
    d = tmp_path / "s"
    shutil.copytree(seq_dir, d)
    seq = TumSequence(d)
    victim = d / seq.frame_info(7).rgb.filename
    victim.write_bytes(victim.read_bytes()[:200])
    k = seq[0].intrinsics
    index = DetectionIndex.from_file(d / "detections.jsonl", seq.timestamps, k.width, k.height)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _, stats = build_map(seq, lambda f: index.for_timestamp(f.timestamp), make_segmenter("box", cfg), cfg,
                             progress=False)
    assert stats.bad_frames == 1 and stats.frames == N - 1
    with pytest.raises(InputError, match=victim.name):
        build_map(seq, lambda f: index.for_timestamp(f.timestamp), make_segmenter("box", cfg), cfg,
                  progress=False, strict=True)


def test_aom_map_skips_a_truncated_png_and_says_so_and_strict_stops(seq_dir, tmp_path, capsys):
    from aom_torch.cli.main import main
    d = tmp_path / "s"
    shutil.copytree(seq_dir, d)
    victim = d / TumSequence(d).frame_info(5).depth.filename
    victim.write_bytes(victim.read_bytes()[:100])
    args = ["map", str(d), "--quiet", "--segmentation", "box", "--no-attributes", "--no-stairs"]
    log = tmp_path / "frames.csv"
    assert main(args + ["--out", str(tmp_path / "o1"), "--frame-log", str(log)]) == 0
    err = capsys.readouterr().err
    assert "skipped frames: 1 unreadable" in err
    rows = log.read_text().splitlines()
    assert rows[0].startswith("index,timestamp,latency_ms,rss_mb") and len(rows) == 1 + N - 1
    assert main(args + ["--out", str(tmp_path / "o2"), "--strict"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("aom map: error:") and victim.name in err[-1]
