"""A full disk and a read-only output folder (issue 10): `aom map` stops with one line naming the
path, and the map stored before stays as it was.

The faults are injected two ways: always (an ``ENOSPC`` from the PLY writer; SQLite's own
``SQLITE_FULL`` through ``PRAGMA max_page_count``), and on a real tiny tmpfs where this process
may mount one (root in a container); those tests say why when they skip.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest

from aom_torch.cli.main import main
from aom_torch.mapping.store import MapStore

ARGS = ["--quiet", "--segmentation", "box", "--no-attributes", "--no-stairs"]


@pytest.fixture(scope="module")
def seq(fault_seq):
    return fault_seq


@pytest.fixture(scope="module")
def cfg(tmp_path_factory):
    p = tmp_path_factory.mktemp("ocfg") / "c.yaml"
    p.write_text("mapping:\n  modeling_period: 3\n")
    return p


def error_lines(stderr: str) -> list[str]:
    """The error lines; the error must be the last line and the only traceback-free one of its kind."""
    lines = stderr.strip().splitlines()
    assert lines and lines[-1].startswith("aom map: error:") and "Traceback" not in stderr, stderr
    return [ln for ln in lines if ln.startswith("aom map: error:")]


def snapshot(out: Path):
    with MapStore(out / "map.db", readonly=True) as st:
        amap = st.load_map()
        objs = sorted((o.id, o.class_name, o.number_of_observations, tuple(o.model.box.center.round(6)),
                       len(o.model.points)) for o in amap.objects)
        refits = st.refits
    return objs, refits, (out / "map.json").read_text()


@pytest.fixture()
def mapped(seq, cfg, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["map", str(seq), "--out", str(out), "--config", str(cfg), *ARGS]) == 0
    capsys.readouterr()
    before = snapshot(out)
    assert before[0], "the first run mapped no object"
    return out, before


def test_enospc_from_the_point_writer_is_one_line_and_keeps_the_map(seq, cfg, mapped, monkeypatch, capsys):
    out, before = mapped
    import aom_torch.mapping.store as store_mod

    def full(path, *a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    monkeypatch.setattr(store_mod, "write_ply", full)
    rc = main(["map", str(seq), "--out", str(out), "--config", str(cfg), *ARGS])
    err = error_lines(capsys.readouterr().err)
    assert rc == 2 and len(err) == 1
    assert "No space left on device" in err[0] and "map.points" in err[0]
    assert snapshot(out) == before
    assert not list(out.rglob("*.tmp"))


def test_sqlite_full_is_one_line_and_keeps_the_map(seq, cfg, mapped, monkeypatch, capsys):
    out, before = mapped
    real_init = MapStore.__init__

    def capped(self, *a, **k):
        real_init(self, *a, **k)
        if not self.readonly:  # SQLite's own SQLITE_FULL: no page may be added to the file
            n = self._db.execute("PRAGMA page_count").fetchone()[0]
            self._db.execute(f"PRAGMA max_page_count = {n}")
    monkeypatch.setattr(MapStore, "__init__", capped)
    rc = main(["map", str(seq), "--out", str(out), "--config", str(cfg), *ARGS])
    err = error_lines(capsys.readouterr().err)
    assert rc == 2 and len(err) == 1 and "the disk is full" in err[0] and "map.db" in err[0]
    monkeypatch.undo()
    # refits that fitted before the file was full stay committed (as after a kill -9); the map
    # opens, is consistent, keeps every object, and map.json (the export) is untouched
    after = snapshot(out)
    with MapStore(out / "map.db", readonly=True) as st:
        assert st.check() == []
    assert {o[0] for o in before[0]} <= {o[0] for o in after[0]} and after[1] >= before[1]
    assert after[2] == before[2]


def test_map_json_that_cannot_be_written_keeps_the_previous_one(tmp_path, monkeypatch):
    from aom_torch.core.errors import OutputError
    from aom_torch.mapping.objects import AttributedObjectMap
    amap = AttributedObjectMap()
    amap.save_json(tmp_path)
    old = (tmp_path / "map.json").read_text()
    real = Path.write_text

    def fail(self, *a, **k):
        if self.name == "map.json.tmp":
            real(self, "{\"partial", encoding="utf-8")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, *a, **k)
    monkeypatch.setattr(Path, "write_text", fail)
    amap.new_object("chair")
    with pytest.raises(OutputError, match="previous map.json is kept"):
        amap.save_json(tmp_path, include_tentative=True)
    monkeypatch.undo()
    assert (tmp_path / "map.json").read_text() == old and not (tmp_path / "map.json.tmp").exists()


# ------------------------------------------------------------------ a real tiny file system
def _mount_tmpfs(where: Path, size: str) -> bool:
    if shutil.which("mount") is None or os.geteuid() != 0:
        return False
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", f"aomtest{uuid.uuid4().hex[:6]}", str(where)],
                       capture_output=True)
    return r.returncode == 0


@pytest.fixture()
def tiny_fs(tmp_path):
    mnt = tmp_path / "mnt"
    if not _mount_tmpfs(mnt, "4m"):
        pytest.skip("cannot mount a tmpfs here (needs root and CAP_SYS_ADMIN); the injected faults above still ran")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def _aom(*args):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-m", "aom_torch.cli.main", *map(str, args)], capture_output=True,
                          text=True, env=env, timeout=300)


def test_a_really_full_disk(seq, cfg, tiny_fs):
    out = tiny_fs / "out"
    r = _aom("map", seq, "--out", out, "--config", cfg, *ARGS)
    assert r.returncode == 0, r.stderr
    before = snapshot(out)
    free = shutil.disk_usage(tiny_fs).free
    with open(tiny_fs / "filler", "wb") as fh:  # leave a few kB
        fh.write(b"\0" * max(free - 8192, 0))
    r = _aom("map", seq, "--out", out, "--config", cfg, *ARGS)
    lines = error_lines(r.stderr)
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert "full" in lines[0] or "No space" in lines[0]
    (tiny_fs / "filler").unlink()
    assert snapshot(out)[0] == before[0]  # every object as before (a commit that fitted may have landed)
    assert json.loads((out / "map.json").read_text()) == json.loads(before[2])


def test_a_read_only_output_folder(seq, cfg, tiny_fs):
    out = tiny_fs / "out"
    r = _aom("map", seq, "--out", out, "--config", cfg, *ARGS)
    assert r.returncode == 0, r.stderr
    before = snapshot(out)
    assert subprocess.run(["mount", "-o", "remount,ro", str(tiny_fs)], capture_output=True).returncode == 0
    try:
        r = _aom("map", seq, "--out", out, "--config", cfg, *ARGS)
        lines = error_lines(r.stderr)
        assert r.returncode == 2 and len(lines) == 1, r.stderr
        assert "read-only" in lines[0].lower()
        assert snapshot(out) == before
    finally:
        subprocess.run(["mount", "-o", "remount,rw", str(tiny_fs)], capture_output=True)
