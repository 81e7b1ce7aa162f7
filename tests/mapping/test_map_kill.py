"""kill -9 during a real ``aom map`` run: map.db opens and holds every object up to its last refit."""

import os
import random
import signal
import subprocess
import sys
import time

import pytest

from aom_torch.mapping.store import MapStore
from aom_torch.sim import generate_sequence


@pytest.fixture(scope="module")
def seq(tmp_path_factory):
    return generate_sequence(tmp_path_factory.mktemp("kseq") / "s", scene="default", seed=5, num_frames=20,
                             width=160, height=120, progress=False)


def _refits(db):
    try:
        with MapStore(db, readonly=True) as st:
            return st.refits
    except Exception:
        return 0


def test_kill_9_during_aom_map_leaves_a_map_that_opens_and_keeps_its_commits(seq, tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("mapping:\n  modeling_period: 2\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    rng = random.Random(7)
    out = tmp_path / "out"
    seen_before = 0
    killed = 0
    for trial in range(2):
        proc = subprocess.Popen([sys.executable, "-m", "aom_torch.cli.main", "map", str(seq), "--out", str(out),
                                 "--config", str(cfg), "--quiet", "--segmentation", "box", "--no-attributes"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env)
        db = out / "map.db"
        deadline = time.time() + 120
        target = seen_before + rng.randint(1, 4)
        while time.time() < deadline and proc.poll() is None and _refits(db) < target:
            time.sleep(0.05)
        committed = _refits(db)
        if proc.poll() is None:
            time.sleep(rng.uniform(0.0, 0.3))
            proc.send_signal(signal.SIGKILL)
            killed += 1
        proc.wait(timeout=60)
        with MapStore(db) as st:               # a writer: sweeps the killed run's stray files
            assert st.check() == []
            assert st.refits >= committed
            amap = st.load_map()
            for o in amap.objects:
                assert o.modeled and len(o.model.points) > 0
            seen_before = st.refits
    assert killed >= 1, "aom map finished before it could be killed: make the sequence longer"
    # a last run to the end extends the map that survived the kills
    rc = subprocess.run([sys.executable, "-m", "aom_torch.cli.main", "map", str(seq), "--out", str(out),
                         "--config", str(cfg), "--quiet", "--segmentation", "box", "--no-attributes"],
                        capture_output=True, env=env, timeout=300).returncode
    assert rc == 0
    with MapStore(out / "map.db", readonly=True) as st:
        assert st.check() == [] and st.load_map().objects
