"""Detections JSON Lines: reading, validation per line, writing, assignment to frames."""

from __future__ import annotations

import json
import re
import warnings

import pytest

from aom_torch.core.errors import InputError
from aom_torch.core.types import Detection
from aom_torch.io.detections import DetectionIndex, read_detections, write_detections

W, H = 640, 480


def line(**kw) -> str:
    d = {"timestamp": 1305031102.175304, "class": "chair", "box": [10.5, 20.2, 100.0, 200.9], "score": 0.91}
    d.update(kw)
    return json.dumps(d)


def where(path, n) -> str:
    return re.escape(f"{path}:{n}:")


def test_reads_and_validates_detections(tmp_path):
    p = tmp_path / "det.jsonl"
    p.write_text(line() + "\n\n   \n" + line(**{"class": "couch", "box": [-5, -5, 700, 500], "extra": 1}) + "\n")
    dets = read_detections(p, W, H)
    assert dets == [Detection("chair", (10, 20, 100, 201), 0.91, 1305031102.175304),
                    Detection("sofa", (0, 0, 640, 480), 0.91, 1305031102.175304)]


def test_write_then_read_round_trip(tmp_path):
    dets = [Detection("bottle", (1, 2, 3, 4), 0.5, 10.25), Detection("stairway", (0, 0, 640, 480), 1.0, 11.0)]
    p = tmp_path / "out.jsonl"
    write_detections(p, dets)
    assert read_detections(p, W, H) == dets
    with pytest.raises(InputError, match="no timestamp"):
        write_detections(p, [Detection("bottle", (1, 2, 3, 4))])


@pytest.mark.parametrize("text, message", [
    (line(**{"class": "giraffe"}), "unknown class 'giraffe'"),
    (line(box=[700, 10, 800, 50]), r"box .* is empty after clamping to the 640x480 image"),
    (line(box=[50, 10, 50, 90]), "box .* is empty after clamping"),
    (line(box=[1, 2, 3]), "box must have 4 values"),
    (line(box="1,2,3,4"), "'box' must be a list of 4 numbers"),
    (line(box=[1, 2, True, 4]), "'box' must be a list of 4 numbers"),
    (line(box=[1, 2, float("nan"), 4]), "box values must be finite"),
    (line(score=1.5), r"score must lie in \[0, 1\]"),
    (line(score="high"), "'score' must be a number"),
    (line(timestamp=None), "'timestamp' must be a finite number"),
    (line(timestamp=10**400), "'timestamp' must be a finite number"),
    ('{"timestamp": 1.0, "class": "chair", "box": [1, 2, 3, 4]}', "missing key\\(s\\) 'score'"),
    ('{"timestamp": 1.0, "class": "chair", ', "not valid JSON"),
    ("[1, 2, 3]", "expected a JSON object"),
    (line(**{"class": 3}), "class must be a string"),
])
def test_bad_lines_name_file_and_line(tmp_path, text, message):
    p = tmp_path / "det.jsonl"
    p.write_text(line() + "\n\n" + text + "\n" + line() + "\n")
    with pytest.raises(InputError, match=where(p, 3) + " " + message):
        read_detections(p, W, H)


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="detections file is missing"):
        read_detections(tmp_path / "none.jsonl", W, H)


# ----------------------------------------------------------------------------- index


def test_index_assigns_to_nearest_frame_within_max_dt_and_counts_the_rest(tmp_path):
    frames = [10.0, 10.033, 10.066]
    dets = [Detection("chair", (0, 0, 1, 1), 0.9, t) for t in (10.0, 10.015, 10.045, 10.0661, 10.2, 9.9)]
    with pytest.warns(UserWarning, match="2 detection\\(s\\) match no frame within 0.02 s"):
        idx = DetectionIndex(dets, frames)
    assert [d.timestamp for d in idx.for_frame(0)] == [10.0, 10.015]
    assert [d.timestamp for d in idx.for_frame(1)] == [10.045]  # 0.012 from 10.033, 0.021 from 10.066
    assert [d.timestamp for d in idx.for_frame(2)] == [10.0661]
    assert idx.num_matched == 4 and idx.num_unmatched == 2
    assert sorted(d.timestamp for d in idx.unmatched) == [9.9, 10.2]
    assert [d.timestamp for d in idx.for_timestamp(10.066)] == [10.0661]
    assert idx.for_timestamp(5.0) == [] and len(idx) == 3


def test_index_from_file_without_unmatched_gives_no_warning(tmp_path):
    p = tmp_path / "det.jsonl"
    p.write_text(line(timestamp=1.0) + "\n" + line(timestamp=2.005) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        idx = DetectionIndex.from_file(p, [1.0, 2.0], W, H)
    assert len(idx.for_timestamp(2.0)) == 1 and idx.num_unmatched == 0


def test_index_warning_names_the_file(tmp_path):
    p = tmp_path / "det.jsonl"
    p.write_text(line(timestamp=100.0) + "\n")
    with pytest.warns(UserWarning, match=re.escape(str(p))):
        DetectionIndex.from_file(p, [1.0], W, H)


def test_index_needs_increasing_frame_stamps():
    with pytest.raises(InputError, match="strictly increasing"):
        DetectionIndex([], [2.0, 1.0])
