"""``aom report``: the self-contained HTML page of a mapping run (aom_torch.viz.report).

The map is built by the real pipeline (box segmenter, shipped attribute model) on a tiny
simulated sequence; the stairway comes from the simulator's ground truth.
"""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess

import numpy as np
import pytest

pytest.importorskip("matplotlib")

from aom_torch.cli.main import main  # noqa: E402
from aom_torch.core.errors import InputError  # noqa: E402
from aom_torch.viz.report import best_view, find_sequence, write_report  # noqa: E402


@pytest.fixture(scope="module")
def mapped(tmp_path_factory):
    from aom_torch.config import config_from_dict, save_config
    from aom_torch.io.detections import DetectionIndex
    from aom_torch.io.tum import TumSequence
    from aom_torch.mapping.objects import Box3D, ObjectData, ObjectModel
    from aom_torch.mapping.pipeline import build_map, load_scorer, make_segmenter
    from aom_torch.mapping.store import MapStore
    from aom_torch.sim import generate_sequence

    root = tmp_path_factory.mktemp("report")
    seq_dir = generate_sequence(root / "seq", scene="default", seed=0, num_frames=14, width=160, height=120,
                                progress=False, workers=1)
    cfg = config_from_dict({"general": {"threads": 1}, "mapping": {"modeling_period": 3}})
    seq = TumSequence(seq_dir)
    index = DetectionIndex.from_file(seq_dir / "detections.jsonl", seq.timestamps, 160, 120)
    out = root / "map"
    out.mkdir()
    with MapStore(out / "map.db") as store:
        mapper, _ = build_map(seq, lambda f: index.for_timestamp(f.timestamp), make_segmenter("box", cfg), cfg,
                              scorer=load_scorer(cfg, required=True), progress=False, store=store)
        gt = json.loads((seq_dir / "groundtruth.json").read_text())
        st = [g for g in gt["objects"] if g["class"] == "stairway"][0]
        data = ObjectData("stairway", Box3D(st["box"]["center"], st["box"]["size"], st["box"]["yaw"]))
        data.parameters = {k: st["parameters"][k] for k in ("step_height", "step_depth", "width", "height", "depth",
                                                            "pitch_deg", "num_steps")}
        data.traversable = True
        store.save_object(ObjectModel(100, data, modeled=True, number_of_observations=5))
    mapper.amap.save_json(out)
    save_config(cfg, out / "config.yaml")
    (out / "run.json").write_text(json.dumps({"sequence": "../seq"}))
    return out, seq_dir, mapper


@pytest.fixture(scope="module")
def report(mapped, tmp_path_factory):
    out, _, _ = mapped
    return write_report(out, tmp_path_factory.mktemp("page") / "r.html")


def _images(page: str) -> list[bytes]:
    return [base64.b64decode(m) for m in re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', page)]


def test_report_page_is_self_contained_and_holds_every_object(mapped, report):
    import cv2

    out, seq_dir, mapper = mapped
    res = report
    page = res.html.read_text(encoding="utf-8")
    # nothing loaded from elsewhere: no links, no scripts, no remote or file URLs, every image inline
    assert not re.search(r"<link|<script|https?://|file:|url\(", page)
    srcs = re.findall(r'src="([^"]*)"', page)
    assert srcs and all(s.startswith("data:image/png;base64,") for s in srcs)
    imgs = _images(page)
    assert len(imgs) == len(srcs)
    for png in imgs:
        img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.size > 0
    modeled = [o for o in mapper.amap.objects if o.modeled]
    assert res.objects == len(modeled) + 1
    for o in modeled:
        assert f"{o.class_name} #{o.id}</h2>" in page
    assert "stairway #100</h2>" in page and 'alt="stairway views"' in page
    assert res.warnings == []
    # the sequence came from run.json, the grid was written beside the page in map_server form
    assert res.occupancy is not None and all(p.is_file() for p in res.occupancy)
    assert res.occupancy[0].name == "r_occupancy.pgm"


def test_convergence_reconstruction_ends_at_the_stored_oad(mapped, report):
    out, _, mapper = mapped
    res = report
    with_oad = [o for o in mapper.amap.objects if o.modeled and o.model.oad is not None and o.model.oad.count]
    assert with_oad and set(res.oad_check) == {o.id for o in with_oad}
    # the running mean of the rescored observations is the OAD the mapping run stored
    assert max(res.oad_check.values()) < 1e-5
    page = res.html.read_text(encoding="utf-8")
    assert page.count('alt="convergence"') == len(with_oad) and page.count('alt="OAD"') == len(with_oad)


def test_report_without_a_sequence_warns_and_leaves_out_grid_and_crops(mapped, tmp_path):
    out, _, _ = mapped
    bare = tmp_path / "bare"
    bare.mkdir()
    for name in ("map.db", "config.yaml"):
        shutil.copy(out / name, bare / name)
    shutil.copytree(out / "map.points", bare / "map.points")
    res = write_report(bare)
    assert res.html == bare / "report.html" and res.occupancy is None
    assert any("no sequence" in w for w in res.warnings)
    page = res.html.read_text(encoding="utf-8")
    assert "best view" not in page and "no sequence found" in page
    assert len(_images(page)) >= 2          # top-down map and OAD bars still there


def test_a_run_json_naming_no_tum_folder_gives_a_page_with_a_warning(mapped, tmp_path):
    out, _, _ = mapped
    d = tmp_path / "bag_run"
    d.mkdir()
    for name in ("map.db", "config.yaml"):
        shutil.copy(out / name, d / name)
    shutil.copytree(out / "map.points", d / "map.points")
    (d / "run.json").write_text(json.dumps({"sequence": str(tmp_path / "recording.bag")}))
    res = write_report(d, convergence=False)
    assert res.occupancy is None and any("recording.bag" in w and "--seq" in w for w in res.warnings)
    with pytest.raises(InputError, match="not a sequence folder"):
        write_report(d, seq=tmp_path)                    # an explicit --seq must be right


def test_find_sequence_order_and_errors(mapped, tmp_path):
    out, seq_dir, _ = mapped
    assert find_sequence(out).resolve() == seq_dir.resolve()                  # run.json, relative
    assert find_sequence(out, seq_dir) == seq_dir                             # --seq wins
    assert find_sequence(tmp_path) is None
    (tmp_path / "run.json").write_text('{"sequence": "nowhere"}')
    with pytest.raises(InputError, match="run.json.*not a sequence folder"):
        find_sequence(tmp_path)
    with pytest.raises(InputError, match="not a sequence folder"):
        find_sequence(out, tmp_path)


def test_best_view_prefers_whole_boxes_then_larger_and_surer_ones():
    h = [{"box2d": (0, 10, 90, 90), "score": 1.0, "frame_index": 0},     # touches the border
         {"box2d": (10, 10, 30, 30), "score": 0.9, "frame_index": 1},
         {"box2d": (10, 10, 50, 50), "score": 0.5, "frame_index": 2},
         {"box2d": (None, None, None, None), "score": 1.0, "frame_index": 3}]
    assert best_view(h, 100, 100)["frame_index"] == 2      # 0.5 * 40 > 0.9 * 20
    assert best_view(h[:1], 100, 100)["frame_index"] == 0
    assert best_view(h[3:], 100, 100) is None


def test_cli_report_writes_the_page_and_refuses_bad_folders_in_one_line(mapped, tmp_path, capsys):
    out, seq_dir, _ = mapped
    page = tmp_path / "cli.html"
    assert main(["report", str(out), "--seq", str(seq_dir), "--out", str(page), "--no-convergence", "--quiet"]) == 0
    assert page.is_file() and "report of" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "missing" in err and err.startswith("aom report: error:")
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no map.db" in capsys.readouterr().err


def test_headless_chromium_renders_the_report(report, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("the chromium binary is not installed (Debian package `chromium`; "
                    "scripts/setup.sh installs it with AOM_SETUP_TEST=1)")
    import cv2

    res = report
    shot = tmp_path / "shot.png"
    subprocess.run([chromium, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                    f"--user-data-dir={tmp_path / 'profile'}", f"--screenshot={shot}", "--window-size=1280,2000",
                    res.html.resolve().as_uri()], check=True, timeout=120, capture_output=True)
    img = cv2.imread(str(shot), cv2.IMREAD_COLOR)
    assert img is not None and img.shape[:2] == (2000, 1280)
    # not blank: the dark header band, the white sections and the figures' colours are all there
    assert img.std() > 20
    assert (img[:40].mean() < 100) and (img[200:].max(axis=2) > 240).mean() > 0.3
    colours = np.unique((img[::4, ::4] // 32).reshape(-1, 3), axis=0)
    assert len(colours) > 20
