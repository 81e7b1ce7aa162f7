"""A second MapStore on a file this process already has open must not drop SQLite's POSIX locks.

Closing *any* descriptor of a file releases every fcntl lock the process holds on it. A WAL
connection holds a SHARED lock on the database file for as long as it is open; another process
that finds the file unlocked takes itself for the last connection, checkpoints and deletes the
WAL under our feet ("database disk image is malformed", seen in the kill -9 test). The lock is
probed from a child process with F_GETLK, as another SQLite process would see it.
"""

import subprocess
import sys

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.mapping.objects import AttributedObjectMap, Box3D
from aom_torch.mapping.store import MapStore

_PROBE = r"""
import fcntl, struct, sys
with open(sys.argv[1], "r+b") as fh:
    want = struct.pack("hhqqi", fcntl.F_WRLCK, 0, 0x40000002, 510, 0)   # SQLite's SHARED byte range
    got = struct.unpack("hhqqi", fcntl.fcntl(fh, fcntl.F_GETLK, want))[0]
print("locked" if got != fcntl.F_UNLCK else "free")
"""

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fcntl lock probe (Linux)")


def _lock_seen_by_another_process(path) -> str:
    return subprocess.run([sys.executable, "-c", _PROBE, str(path)], capture_output=True, text=True,
                          check=True).stdout.strip()


@pytest.fixture
def db(tmp_path):
    amap = AttributedObjectMap(attribute_names=("wood",))
    o = amap.new_object("chair")
    o.model.points = np.zeros((3, 3))
    o.model.weights = np.ones(3)
    o.model.box = Box3D.from_points(o.model.points)
    o.modeled = True
    p = tmp_path / "map.db"
    with MapStore(p) as st:
        st.save_refit([o])
    return p


@pytest.mark.parametrize("second_readonly", [True, False])
def test_opening_a_second_store_keeps_the_first_ones_lock(db, second_readonly):
    with MapStore(db, readonly=True) as first:
        assert first.refits == 1
        assert _lock_seen_by_another_process(db) == "locked"
        with MapStore(db, readonly=second_readonly) as second:
            assert second.refits == 1
        assert _lock_seen_by_another_process(db) == "locked"   # before the fix: "free"
        assert first.refits == 1


def test_a_failed_open_leaves_no_connection_behind(tmp_path):
    p = tmp_path / "map.db"
    with MapStore(p):          # a writer creates the empty schema ...
        pass
    import sqlite3

    sqlite3.connect(str(p)).execute("DROP TABLE merges").connection.commit()
    for _ in range(3):
        with pytest.raises(InputError, match="incomplete"):
            MapStore(p, readonly=True)
    # no connection of ours is left open on the file: it is unlocked for another process
    assert _lock_seen_by_another_process(p) == "free"


def test_a_non_sqlite_file_is_still_refused_when_another_store_is_open(db, tmp_path):
    other = tmp_path / "other.db"
    other.write_bytes(b"not a database at all, a short file of text")
    with MapStore(db, readonly=True):
        with pytest.raises(InputError, match="not an SQLite file"):
            MapStore(other)
    assert other.read_bytes().startswith(b"not a database")
