"""kill -9 during a mapping run leaves a map.db that opens and holds the last committed refit."""

import os
import random
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from aom_torch.mapping.store import MapStore

# The writer: refit r rewrites objects 0..3 with content that encodes r, adds object 1000 + r
# with one observation, merges 1000 + (r - 1) into object 0, all in one transaction, and
# prints r once the commit returned.
WRITER = textwrap.dedent("""
    import sys
    import numpy as np
    from aom_torch.attributes.oad import ObjectAttributeDescriptor
    from aom_torch.mapping.objects import Box3D, ObjectData, ObjectModel, Observation
    from aom_torch.mapping.store import MapStore

    st = MapStore(sys.argv[1])
    r = st.refits
    while True:
        r += 1
        objs = []
        for i in range(4):
            n = 500 + (7 * r + i) % 1500
            o = ObjectModel(i, ObjectData("chair"), modeled=True, number_of_observations=r)
            o.model.points = np.full((n, 3), float(r)) + np.arange(n)[:, None] * 1e-3
            o.model.weights = np.full(n, float(i + 1))
            o.model.box = Box3D.from_points(o.model.points)
            o.model.oad = ObjectAttributeDescriptor(("a", "b"), [0.5, (r % 10) / 10], r)
            objs.append(o)
        new = ObjectModel(1000 + r, ObjectData("sofa"), modeled=True, number_of_observations=1)
        new.model.points = np.full((50, 3), float(r))
        objs.append(new)
        obs = Observation("sofa", float(r), r, (0, 0, 10, 10), np.zeros((5, 3)))
        with st.transaction():
            st.record_observation(1000 + r, obs)
            st.record_observation(0, Observation("chair", float(r), r, (0, 0, 10, 10), np.zeros((5, 3))))
            st.save_refit(objs, merges=[(0, 1000 + r - 1, float(r))] if r > 1 else [])
        print(r, flush=True)
""")


def _check_state(path, last_printed):
    with MapStore(path) as st:
        assert st.check() == []
        R = st.refits
        assert R >= last_printed, "a committed refit was lost"
        amap = st.load_map()
        ids = [o.id for o in amap.objects]
        assert ids == [0, 1, 2, 3, 1000 + R]
        for o in amap.objects[:4]:
            n = 500 + (7 * R + o.id) % 1500
            assert len(o.model.points) == n and o.number_of_observations == R
            np.testing.assert_allclose(o.model.points[:, 0], R + np.arange(n) * 1e-3, rtol=1e-6)
            np.testing.assert_allclose(o.model.weights, o.id + 1)
            assert o.model.oad.count == R and o.model.oad.values[1] == pytest.approx((R % 10) / 10)
        assert len(st.merges()) == R - 1
        assert len(st.observation_history(0)) == 2 * R - 1
        assert len(st.observation_history(1000 + R)) == 1
        files = sorted(p.name for p in (path.parent / "map.points").iterdir())
        assert len(files) == 5, files  # the writer swept the stray files of the killed revision
    return R


def test_kill_9_at_random_times_leaves_a_consistent_map(tmp_path):
    path = tmp_path / "map.db"
    rng = random.Random(1234)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([os.getcwd(), os.environ.get("PYTHONPATH", "")]))
    results = []
    for trial in range(5):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env)
        first = proc.stdout.readline()          # wait until it commits at least once
        assert first.strip(), proc.stderr.read()
        time.sleep(rng.uniform(0.0, 0.6))
        os.kill(proc.pid, signal.SIGKILL)
        out, _ = proc.communicate()
        assert proc.returncode == -signal.SIGKILL
        printed = [int(x) for x in (first + out).split()]
        results.append((printed[-1], _check_state(path, printed[-1])))
    assert all(r >= p for p, r in results)
    assert results[-1][1] > results[0][1]
