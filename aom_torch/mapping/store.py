"""The map on disk: SQLite (``map.db``, standard library only) with model points as PLY files.

Layout, in the folder of the database::

    map.db               objects, OADs, observation history, merges (schema below)
    map.points/<id>-<revision>.ply   model points (+ weights) of each object revision

Crash safety: WAL journal, one transaction per refit (:meth:`MapStore.save_refit`), and the
PLY of a revision is written (temporary file + rename) *before* the transaction that points
at it commits; the file of the revision it replaces is deleted only after the commit. A
process killed at any moment (``kill -9``) therefore leaves a database that opens and holds
every object as of its last committed refit, each pointing at a complete PLY. Files of
uncommitted revisions are swept away the next time a writer opens the store. (WAL with
``synchronous=NORMAL`` survives a killed process; after a power cut the last commits may
roll back, the database stays consistent.)

Schema (``PRAGMA application_id`` marks the file as ours, ``PRAGMA user_version`` holds
:data:`STORE_VERSION`):

- ``meta(key, value)``: ``frame``, ``attribute_names`` (JSON), ``next_id``, ``refits``;
- ``objects``: one row per live object (ObjectModel.msg fields, box, parametric model,
  ``points`` path relative to the folder, ``revision``);
- ``oad_values(object_id, position, attribute, value)`` and ``objects.oad_count``;
- ``observations``: time, frame index, 2D box, 3D box, score, point count per observation;
  the rows of a merged-away object move to the object that absorbed it;
- ``merges(kept, absorbed, time)``: the audit log of Alg. 5.2.

All SQL is parameterised. A file that is not an SQLite database, or one of another
application or of a newer schema, raises a one-line :class:`InputError` naming the file.

Example:
    >>> import tempfile, numpy as np
    >>> from aom_torch.mapping.objects import AttributedObjectMap, Box3D
    >>> d = tempfile.mkdtemp()
    >>> amap = AttributedObjectMap(attribute_names=("wood", "metal"))
    >>> chair = amap.new_object("chair")
    >>> chair.model.points = np.zeros((4, 3)); chair.model.weights = np.ones(4)
    >>> chair.model.box = Box3D.from_points(chair.model.points); chair.modeled = True
    >>> with MapStore(f"{d}/map.db") as store:
    ...     store.save_refit([chair])
    >>> with MapStore(f"{d}/map.db") as store:
    ...     [(o.id, o.class_name, len(o.model.points)) for o in store.load_map().objects]
    [(0, 'chair', 4)]
"""

from __future__ import annotations

import json
import math
import os
import sqlite3
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterable, Iterator, Optional, Sequence

import numpy as np

from aom_torch.attributes.oad import ObjectAttributeDescriptor
from aom_torch.core.classes import CLASSES
from aom_torch.core.errors import InputError, OutputError, PathLike
from aom_torch.io.ply import read_ply, write_ply
from aom_torch.mapping.objects import AttributedObjectMap, Box3D, ObjectData, ObjectModel, Observation, safe_child_path

__all__ = ["MapStore", "STORE_VERSION", "APPLICATION_ID"]

STORE_VERSION = 1
APPLICATION_ID = 0x414F4D31  # "AOM1"
_SQLITE_MAGIC = b"SQLite format 3\x00"
# (st_dev, st_ino) of each database file -> connections this process has open on it
_OPEN_CONNECTIONS: dict[tuple[int, int], int] = {}

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE objects (
    id INTEGER PRIMARY KEY,
    class TEXT NOT NULL,
    modeled INTEGER NOT NULL,
    number_of_observations INTEGER NOT NULL,
    initial_observation REAL,
    last_observation REAL,
    box_cx REAL, box_cy REAL, box_cz REAL, box_sx REAL, box_sy REAL, box_sz REAL, box_yaw REAL,
    points TEXT,
    num_points INTEGER NOT NULL DEFAULT 0,
    has_weights INTEGER NOT NULL DEFAULT 0,
    oad_count INTEGER,
    parameters TEXT NOT NULL DEFAULT '{}',
    uncertainty TEXT NOT NULL DEFAULT '{}',
    traversable INTEGER,
    traversable_reason TEXT NOT NULL DEFAULT '',
    revision INTEGER NOT NULL DEFAULT 0
);
CREATE TABLE oad_values (
    object_id INTEGER NOT NULL REFERENCES objects(id) ON DELETE CASCADE,
    position INTEGER NOT NULL,
    attribute TEXT NOT NULL,
    value REAL NOT NULL,
    PRIMARY KEY (object_id, position)
);
CREATE TABLE observations (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    object_id INTEGER NOT NULL REFERENCES objects(id) ON DELETE CASCADE,
    time REAL NOT NULL,
    frame_index INTEGER,
    x0 INTEGER, y0 INTEGER, x1 INTEGER, y1 INTEGER,
    box_cx REAL, box_cy REAL, box_cz REAL, box_sx REAL, box_sy REAL, box_sz REAL,
    score REAL,
    num_points INTEGER NOT NULL,
    attributes BLOB
);
CREATE INDEX observations_by_object ON observations(object_id, time);
CREATE TABLE merges (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    kept INTEGER NOT NULL,
    absorbed INTEGER NOT NULL,
    time REAL
);
"""


def _num(v: float) -> Optional[float]:
    """NaN (an unknown time) is stored as NULL."""
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def _nan(v: Optional[float]) -> float:
    return float("nan") if v is None else float(v)


class MapStore:
    """An attributed object map in SQLite plus PLY files; see the module docstring.

    Args:
        path: the database file (created with its folder if missing).
        readonly: open without writing anything (no schema creation, no sweeping of stray
            files); for readers while a mapping run writes.
    """

    def __init__(self, path: PathLike, readonly: bool = False):
        # Readers once read a sound file as "malformed" in the kill -9 test; the cause was the
        # header check dropping this process's SQLite locks (see _check_header), now fixed. A
        # reader still retries a few times before it calls the file corrupt; a writer never does.
        for attempt in range(5 if readonly else 1):
            try:
                self._init(path, readonly)
                return
            except InputError as exc:
                if "malformed" not in str(exc) or attempt == 4 or not readonly:
                    raise
                import logging
                import time

                logging.getLogger(__name__).info("%s read as malformed; retrying (%d)", path, attempt + 1)
                time.sleep(0.1 * (attempt + 1))

    def _init(self, path: PathLike, readonly: bool) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self.root = self.path.parent.resolve() if self.path.parent.exists() else self.path.parent
        self.points_dir_name = f"{self.path.stem}.points"
        self._pending_delete: list[Path] = []   # superseded files: deleted after the commit
        self._pending_new: list[Path] = []      # files of this transaction: deleted on rollback
        self._in_tx = False
        self._key: Optional[tuple[int, int]] = None
        self._check_header()
        if not readonly:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.root = self.path.parent.resolve()
        elif not self.path.is_file():
            raise InputError("map database is missing", self.path)
        try:
            if readonly:
                self._db = self._connect_reader()
            else:
                self._db = sqlite3.connect(str(self.path), isolation_level=None)
            # text that is not UTF-8 (a damaged file) reads as replacement characters, never raises
            self._track()
            self._db.text_factory = lambda b: b.decode("utf-8", "replace")
            self._db.execute("PRAGMA foreign_keys = ON")
            self._open_schema()
        except InputError:
            self._close_quietly()    # never leave a connection open behind an error (see _check_header)
            raise
        except sqlite3.OperationalError as exc:
            self._close_quietly()
            if not readonly and ("readonly" in str(exc) or "unable to open" in str(exc) or "full" in str(exc)
                                 or not os.access(self.root, os.W_OK)):
                raise self._write_error(exc) from None
            raise InputError(f"not a usable map database ({exc})", self.path) from None
        except (sqlite3.DatabaseError, UnicodeDecodeError) as exc:  # a damaged schema may not even decode
            self._close_quietly()
            raise InputError(f"not a usable map database ({type(exc).__name__}: {exc})", self.path) from None
        if not readonly:
            try:
                self._sweep()
            except sqlite3.DatabaseError as exc:
                self._close_quietly()
                raise InputError(f"map database is corrupt ({exc})", self.path) from None

    # ------------------------------------------------------------------ opening
    def _connect_reader(self) -> sqlite3.Connection:
        """A connection that never writes the map. Where the folder is writable it is an ordinary
        connection with ``query_only`` (it may then recover the WAL and create ``-shm`` as SQLite
        readers do; a ``mode=ro`` connection sometimes read a just-closed WAL database as
        "malformed"); on read-only media, ``mode=ro``."""
        uri = f"file:{self.path.resolve()}"
        if os.access(self.path.parent, os.W_OK) and os.access(self.path, os.W_OK):
            db = sqlite3.connect(f"{uri}?mode=rw", uri=True, isolation_level=None)
            db.execute("PRAGMA query_only = ON")
            return db
        db = sqlite3.connect(f"{uri}?mode=ro", uri=True, isolation_level=None)
        try:
            db.execute("SELECT 1 FROM sqlite_master LIMIT 1").fetchall()
            return db
        except sqlite3.OperationalError:  # read-only media: no -shm can be made; nobody can be writing
            db.close()
            return sqlite3.connect(f"{uri}?mode=ro&immutable=1", uri=True, isolation_level=None)

    def _track(self) -> None:
        """Count this process's open connections per database file (see :meth:`_check_header`)."""
        try:
            st = self.path.stat()
        except OSError:  # pragma: no cover - the file was just opened
            return
        self._key = (st.st_dev, st.st_ino)
        _OPEN_CONNECTIONS[self._key] = _OPEN_CONNECTIONS.get(self._key, 0) + 1

    def _check_header(self) -> None:
        """Refuse a file that is not SQLite before SQLite sees it (SQLite would take a short file of
        other bytes for an empty database and overwrite it).

        The header is read with an ordinary file descriptor only while this process has no
        connection open on the file: closing any descriptor of a file drops every POSIX lock the
        process holds on it, SQLite's included, and another process could then checkpoint and
        delete a WAL that a connection of ours still uses -- the "malformed" reads once seen in
        the kill -9 test (SQLite's "How To Corrupt", section 2.2). An open connection means that
        the header was checked when it opened."""
        if self.path.is_dir():
            raise InputError("map database path is a folder", self.path)
        try:
            st = self.path.stat()
        except OSError:
            return
        if _OPEN_CONNECTIONS.get((st.st_dev, st.st_ino), 0) > 0:
            return
        if self.path.is_file() and st.st_size > 0:
            with open(self.path, "rb") as fh:
                head = fh.read(16)
            if head != _SQLITE_MAGIC:
                raise InputError("not a map database (not an SQLite file)", self.path)

    def _open_schema(self) -> None:
        db = self._db
        app = db.execute("PRAGMA application_id").fetchone()[0]
        version = db.execute("PRAGMA user_version").fetchone()[0]
        tables = {r[0] for r in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if app == 0 and version == 0 and not tables:
            if self.readonly:
                raise InputError("map database is empty", self.path)
            db.execute("PRAGMA journal_mode = WAL")
            db.execute("PRAGMA synchronous = NORMAL")
            with self._transaction():
                for stmt in _SCHEMA.split(";"):
                    if stmt.strip():
                        db.execute(stmt)
                db.execute(f"PRAGMA application_id = {APPLICATION_ID}")
                db.execute(f"PRAGMA user_version = {STORE_VERSION}")
                db.executemany("INSERT INTO meta (key, value) VALUES (?, ?)",
                               [("frame", "world"), ("attribute_names", "[]"), ("next_id", "0"), ("refits", "0")])
            self._has_obs_attributes = True
            return
        if app != APPLICATION_ID:
            raise InputError("not a map database (an SQLite database of another application)", self.path)
        if version > STORE_VERSION:
            raise InputError(f"map database schema version {version} is newer than this aom_torch's "
                             f"{STORE_VERSION}; upgrade aom_torch", self.path)
        if version < 1 or not {"meta", "objects", "oad_values", "observations", "merges"} <= tables:
            raise InputError(f"map database is incomplete (schema version {version}, tables {sorted(tables)})",
                             self.path)
        cols = {r[1] for r in db.execute("PRAGMA table_info(observations)")}
        self._has_obs_attributes = "attributes" in cols
        if not self.readonly:
            db.execute("PRAGMA journal_mode = WAL")
            db.execute("PRAGMA synchronous = NORMAL")
            if not self._has_obs_attributes:  # a map of an earlier aom_torch: add the column (NULL there)
                db.execute("ALTER TABLE observations ADD COLUMN attributes BLOB")
                self._has_obs_attributes = True

    def _close_quietly(self) -> None:
        db = getattr(self, "_db", None)
        if db is not None:
            try:
                db.close()
            except sqlite3.Error:  # pragma: no cover
                pass
            self._db = None  # type: ignore[assignment]
            key = getattr(self, "_key", None)
            if key is not None:
                n = _OPEN_CONNECTIONS.get(key, 0) - 1
                if n > 0:
                    _OPEN_CONNECTIONS[key] = n
                else:
                    _OPEN_CONNECTIONS.pop(key, None)
                self._key = None

    def close(self) -> None:
        """Close the database (idempotent)."""
        self._close_quietly()

    def __del__(self) -> None:
        self._close_quietly()

    def __enter__(self) -> "MapStore":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    @property
    def points_dir(self) -> Path:
        return self.root / self.points_dir_name

    def _sweep(self) -> None:
        """Delete point files no committed row points at (from revisions that never committed)."""
        d = self.points_dir
        if not d.is_dir():
            return
        live = {r[0] for r in self._db.execute("SELECT points FROM objects WHERE points IS NOT NULL")}
        for f in d.iterdir():
            rel = f"{self.points_dir_name}/{f.name}"
            if f.is_file() and rel not in live and (f.suffix in (".ply", ".tmp")):
                try:
                    f.unlink()
                except OSError:  # pragma: no cover
                    pass

    # ------------------------------------------------------------------ transactions
    @contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        if self.readonly:
            raise InputError("map database is open read-only", self.path)
        if self._in_tx:  # nested: part of the enclosing transaction
            yield self._db
            return
        self._in_tx = True
        committed = False
        try:
            try:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    yield self._db
                except BaseException:
                    self._rollback()
                    raise
                try:
                    self._db.execute("COMMIT")
                except sqlite3.Error:
                    self._rollback()
                    raise
                committed = True
            except sqlite3.OperationalError as exc:
                raise self._write_error(exc) from None
            except sqlite3.DatabaseError as exc:  # "database disk image is malformed" and the like
                raise InputError(f"map database is corrupt ({exc}); nothing was written", self.path) from None
            except OSError as exc:  # a PLY that cannot be written: full disk, read-only folder
                if isinstance(exc, OutputError):
                    raise
                raise OutputError(f"cannot write the map's point files ({exc.strerror or exc}); "
                                  "the map keeps its last commit", exc.filename or self.points_dir) from None
        finally:
            self._in_tx = False
            # after a commit the superseded files go; after a rollback this transaction's own
            stale = self._pending_delete if committed else self._pending_new
            for f in stale:
                try:
                    f.unlink()
                except OSError:
                    pass
            self._pending_delete, self._pending_new = [], []

    def _rollback(self) -> None:
        try:
            self._db.execute("ROLLBACK")
        except sqlite3.Error:  # SQLite rolled back already (e.g. SQLITE_FULL)
            pass

    def _write_error(self, exc: sqlite3.Error) -> OutputError:
        """One line for a write SQLite refused: full disk, read-only file or folder."""
        msg = str(exc)
        if "full" in msg:
            why = "the disk is full"
        elif "readonly" in msg or "read-only" in msg or not os.access(self.root, os.W_OK):
            why = "the database or its folder is read-only"
        else:
            why = msg
        return OutputError(f"cannot write the map database ({why}); the map keeps its last commit", self.path)

    @contextmanager
    def transaction(self) -> Iterator["MapStore"]:
        """Group several calls (``save_object``, ``record_observation``, ...) into one commit."""
        with self._transaction():
            yield self

    # ------------------------------------------------------------------ meta
    def _meta(self, key: str) -> Optional[str]:
        row = self._db.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        return None if row is None else row[0]

    def _set_meta(self, key: str, value: str) -> None:
        self._db.execute("INSERT INTO meta (key, value) VALUES (?, ?) "
                         "ON CONFLICT(key) DO UPDATE SET value = excluded.value", (key, value))

    def set_map_info(self, frame: Optional[str] = None, attribute_names: Optional[Sequence[str]] = None,
                     next_id: Optional[int] = None) -> None:
        """Record the map's frame, attribute list and next free object id."""
        with self._transaction():
            if frame is not None:
                self._set_meta("frame", str(frame))
            if attribute_names is not None:
                self._set_meta("attribute_names", json.dumps(list(attribute_names)))
            if next_id is not None:
                self._bump_next_id(int(next_id) - 1)

    def _bump_next_id(self, used_id: int) -> None:
        cur = int(self._meta("next_id") or 0)
        if used_id + 1 > cur:
            self._set_meta("next_id", str(used_id + 1))

    @property
    def refits(self) -> int:
        """Number of committed :meth:`save_refit` calls."""
        return int(self._meta("refits") or 0)

    # ------------------------------------------------------------------ writing
    def _write_object(self, obj: ObjectModel) -> None:
        if obj.class_name not in CLASSES:
            raise InputError(f"object {obj.id}: unknown class {obj.class_name!r}")
        m = obj.model
        row = self._db.execute("SELECT revision, points FROM objects WHERE id = ?", (int(obj.id),)).fetchone()
        revision = (row[0] + 1) if row else 1
        old_points = row[1] if row else None
        rel = None
        pts = np.asarray(m.points, dtype=np.float64).reshape(-1, 3)
        has_w = len(m.weights) == len(pts) and len(pts) > 0
        if len(pts):
            self.points_dir.mkdir(parents=True, exist_ok=True)
            rel = f"{self.points_dir_name}/{int(obj.id)}-{revision}.ply"
            write_ply(self.root / rel, pts, weights=np.asarray(m.weights) if has_w else None)
            self._pending_new.append(self.root / rel)
        box = m.box if m.box is not None else (obj.current_box() if obj.observations else None)
        bvals: tuple[Optional[float], ...] = (None,) * 7
        if box is not None:
            bvals = (*map(float, box.center), *map(float, box.size), float(box.yaw))
        oad = m.oad
        vals = (
            obj.class_name, int(bool(obj.modeled)), int(obj.number_of_observations),
            _num(obj.initial_observation), _num(obj.last_observation), *bvals,
            rel, int(len(pts)), int(has_w), None if oad is None else int(oad.count),
            json.dumps(m.parameters, default=float), json.dumps(m.uncertainty, default=float),
            None if m.traversable is None else int(bool(m.traversable)), str(m.traversable_reason or ""),
            revision,
        )
        cols = ("class, modeled, number_of_observations, initial_observation, last_observation, "
                "box_cx, box_cy, box_cz, box_sx, box_sy, box_sz, box_yaw, points, num_points, has_weights, "
                "oad_count, parameters, uncertainty, traversable, traversable_reason, revision")
        if row:
            sets = ", ".join(f"{c.strip()} = ?" for c in cols.split(","))
            self._db.execute(f"UPDATE objects SET {sets} WHERE id = ?", (*vals, int(obj.id)))
        else:
            marks = ", ".join("?" * (len(vals) + 1))
            self._db.execute(f"INSERT INTO objects (id, {cols}) VALUES ({marks})", (int(obj.id), *vals))
        self._db.execute("DELETE FROM oad_values WHERE object_id = ?", (int(obj.id),))
        if oad is not None:
            self._db.executemany(
                "INSERT INTO oad_values (object_id, position, attribute, value) VALUES (?, ?, ?, ?)",
                [(int(obj.id), i, n, float(v)) for i, (n, v) in enumerate(zip(oad.names, oad.values))])
        self._bump_next_id(int(obj.id))
        if old_points and old_points != rel:
            self._pending_delete.append(self.root / old_points)

    def save_object(self, obj: ObjectModel) -> None:
        """Insert or update one object (its PLY first), in one transaction."""
        with self._transaction():
            self._write_object(obj)

    def _write_merge(self, kept: int, absorbed: int, time: float) -> None:
        kept, absorbed = int(kept), int(absorbed)
        self._db.execute("INSERT INTO merges (kept, absorbed, time) VALUES (?, ?, ?)", (kept, absorbed, _num(time)))
        exists = self._db.execute("SELECT 1 FROM objects WHERE id = ?", (kept,)).fetchone()
        row = self._db.execute("SELECT points FROM objects WHERE id = ?", (absorbed,)).fetchone()
        if exists:
            self._db.execute("UPDATE observations SET object_id = ? WHERE object_id = ?", (kept, absorbed))
        if row is not None:
            self._db.execute("DELETE FROM objects WHERE id = ?", (absorbed,))
            if row[0]:
                self._pending_delete.append(self.root / row[0])

    def record_merge(self, kept: int, absorbed: int, time: float = float("nan")) -> None:
        """Log that ``absorbed`` was merged into ``kept`` (Alg. 5.2): its history moves, its row goes."""
        with self._transaction():
            self._write_merge(kept, absorbed, time)

    def save_refit(self, objs: Iterable[ObjectModel], merges: Iterable[Any] = ()) -> None:
        """One refit in one transaction: the refit (and merged-into) objects, then the merges.

        Args:
            objs: objects to write (their PLYs are written before the commit).
            merges: records with ``kept``, ``absorbed``, ``time`` (the mapper's
                ``MergeRecord``) or ``(kept, absorbed, time)`` tuples.
        """
        with self._transaction():
            objs = list(objs)
            absorbed = set()
            recs = []
            for m in merges:
                kept, gone, t = (m.kept, m.absorbed, m.time) if hasattr(m, "kept") else tuple(m)
                recs.append((kept, gone, t))
                absorbed.add(int(gone))
            for o in objs:
                if int(o.id) not in absorbed:
                    self._write_object(o)
            for kept, gone, t in recs:
                self._write_merge(kept, gone, t)
            self._set_meta("refits", str(self.refits + 1))

    def save_map(self, amap: AttributedObjectMap) -> None:
        """Write every object of ``amap`` and its frame/attributes, in one transaction."""
        with self._transaction():
            self._set_meta("frame", amap.frame)
            self._set_meta("attribute_names", json.dumps(list(amap.attribute_names)))
            for o in amap.objects:
                self._write_object(o)
            self._bump_next_id(amap.next_id - 1)

    def _observation_row(self, object_id: int, obs: Observation) -> tuple:
        b2 = tuple(int(v) for v in obs.box2d) if obs.box2d is not None else (None,) * 4
        if len(b2) != 4:
            raise InputError(f"observation box2d must be 4 numbers, got {obs.box2d!r}")
        b3: tuple[Optional[float], ...] = (None,) * 6
        if obs.box is not None:
            b3 = (*map(float, obs.box.center), *map(float, obs.box.size))
        attrs = None
        if obs.attributes is not None:
            a = np.asarray(obs.attributes, dtype="<f4").reshape(-1)
            attrs = a.tobytes() if np.all(np.isfinite(a)) else None
        return (int(object_id), float(obs.timestamp), int(obs.frame_index), *b2, *b3,
                _num(float(obs.score)), int(len(obs.points)), attrs)

    def record_observation(self, object_id: int, obs: Observation) -> None:
        """Append one observation to the history of ``object_id``.

        An object not yet in the database gets a tentative row (class, not modeled).
        """
        self.record_observations([(object_id, obs)])

    def record_observations(self, items: Iterable[tuple[int, Observation]]) -> None:
        """Append several ``(object_id, observation)`` pairs in one transaction."""
        with self._transaction():
            for object_id, obs in items:
                if self._db.execute("SELECT 1 FROM objects WHERE id = ?", (int(object_id),)).fetchone() is None:
                    if obs.class_name not in CLASSES:
                        raise InputError(f"observation of unknown class {obs.class_name!r}")
                    self._db.execute("INSERT INTO objects (id, class, modeled, number_of_observations) "
                                     "VALUES (?, ?, 0, 0)", (int(object_id), obs.class_name))
                    self._bump_next_id(int(object_id))
                self._db.execute(
                    "INSERT INTO observations (object_id, time, frame_index, x0, y0, x1, y1, box_cx, box_cy, "
                    "box_cz, box_sx, box_sy, box_sz, score, num_points, attributes) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)", self._observation_row(object_id, obs))

    # ------------------------------------------------------------------ reading
    def observation_history(self, object_id: int) -> list[dict[str, Any]]:
        """The stored observations of one object, oldest first (time, frame, boxes, score, points,
        and ``attributes``: the ``(K,)`` float32 probabilities of that view, or None when the run
        had no attribute stage or the map predates the column)."""
        if self._has_obs_attributes:
            cur = self._db.execute(
                "SELECT time, frame_index, x0, y0, x1, y1, box_cx, box_cy, box_cz, box_sx, box_sy, box_sz, score, "
                "num_points, attributes FROM observations WHERE object_id = ? ORDER BY time, id", (int(object_id),))
        else:  # a read-only map of an earlier version (the column is added when a writer opens it)
            cur = self._db.execute(
                "SELECT time, frame_index, x0, y0, x1, y1, box_cx, box_cy, box_cz, box_sx, box_sy, box_sz, score, "
                "num_points, NULL FROM observations WHERE object_id = ? ORDER BY time, id", (int(object_id),))
        out = []
        for r in cur:
            rec: dict[str, Any] = {"time": r[0], "frame_index": r[1], "box2d": tuple(r[2:6]),
                                   "score": r[12], "num_points": r[13], "attributes": None}
            if r[6] is not None:
                rec["box"] = Box3D(r[6:9], r[9:12])
            if isinstance(r[14], (bytes, bytearray)) and len(r[14]) % 4 == 0:
                rec["attributes"] = np.frombuffer(r[14], dtype="<f4").copy()
            out.append(rec)
        return out

    def merges(self) -> list[tuple[int, int, float]]:
        """The merge log ``(kept, absorbed, time)``, oldest first."""
        return [(r[0], r[1], _nan(r[2])) for r in self._db.execute("SELECT kept, absorbed, time FROM merges ORDER BY id")]

    def load_map(self, include_tentative: bool = False, load_points: bool = True) -> AttributedObjectMap:
        """The stored map: objects (modeled ones, tentative ones too if asked), OADs, points.

        Tentative objects have no stored queue of observations (only their history), so by
        default they are left out; ``next_id`` stays above every stored id either way.
        """
        try:
            return self._load(include_tentative, load_points)
        except sqlite3.DatabaseError as exc:
            raise InputError(f"map database is corrupt ({exc})", self.path) from None
        except (TypeError, ValueError, OverflowError) as exc:  # a row holding text where numbers belong, etc.
            if isinstance(exc, InputError):
                raise
            raise InputError(f"map database holds a malformed value ({type(exc).__name__}: {exc})",
                             self.path) from None

    def _load(self, include_tentative: bool, load_points: bool) -> AttributedObjectMap:
        try:
            names = tuple(json.loads(self._meta("attribute_names") or "[]"))
        except json.JSONDecodeError:
            raise InputError("map database has a corrupt attribute list", self.path) from None
        amap = AttributedObjectMap(frame=self._meta("frame") or "world", attribute_names=names)
        oads: dict[int, list[tuple[str, float]]] = {}
        for oid, _, name, value in self._db.execute(
                "SELECT object_id, position, attribute, value FROM oad_values ORDER BY object_id, position"):
            oads.setdefault(oid, []).append((name, value))
        max_id = -1
        for r in self._db.execute(
                "SELECT id, class, modeled, number_of_observations, initial_observation, last_observation, "
                "box_cx, box_cy, box_cz, box_sx, box_sy, box_sz, box_yaw, points, num_points, has_weights, "
                "oad_count, parameters, uncertainty, traversable, traversable_reason FROM objects ORDER BY id"):
            oid = int(r[0])
            max_id = max(max_id, oid)
            if not (r[2] or include_tentative):
                continue
            if r[1] not in CLASSES:
                raise InputError(f"object {oid} has unknown class {r[1]!r}", self.path)
            data = ObjectData(r[1])
            if r[6] is not None:
                data.box = Box3D(r[6:9], r[9:12], float(r[12] or 0.0))
            if r[13] and load_points:
                ply = safe_child_path(self.root, r[13], self.path)
                pts, props = read_ply(ply)
                if len(pts) != r[14]:
                    raise InputError(f"object {oid}: {ply.name} holds {len(pts)} points, the database {r[14]}",
                                     self.path)
                data.points = pts
                data.weights = props.get("weight", np.ones(len(pts))) if r[15] else np.ones(len(pts))
            if r[16] is not None:
                pairs = oads.get(oid, [])
                data.oad = ObjectAttributeDescriptor(tuple(n for n, _ in pairs), np.array([v for _, v in pairs]),
                                                     int(r[16]))
            try:
                data.parameters = dict(json.loads(r[17] or "{}"))
                data.uncertainty = dict(json.loads(r[18] or "{}"))
            except (json.JSONDecodeError, TypeError, ValueError):
                raise InputError(f"object {oid} has corrupt parameters", self.path) from None
            data.traversable = None if r[19] is None else bool(r[19])
            data.traversable_reason = r[20] or ""
            amap.objects.append(ObjectModel(oid, data, modeled=bool(r[2]), number_of_observations=int(r[3]),
                                            initial_observation=_nan(r[4]), last_observation=_nan(r[5])))
        amap.next_id = max(int(self._meta("next_id") or 0), max_id + 1)
        return amap

    def export_json(self, out_dir: Optional[PathLike] = None, include_tentative: bool = False) -> Path:
        """Write ``map.json`` and ``objects/<id>.ply`` (DESIGN.md, Outputs) into ``out_dir``
        (default: the database's folder); returns the path of ``map.json``."""
        amap = self.load_map(include_tentative=include_tentative)
        return amap.save_json(self.root if out_dir is None else out_dir, include_tentative=include_tentative)

    def check(self) -> list[str]:
        """Problems found by SQLite's integrity and foreign-key checks and in the point files;
        empty when the store is consistent."""
        probs = [r[0] for r in self._db.execute("PRAGMA integrity_check") if r[0] != "ok"]
        probs += [f"foreign key: {tuple(r)}" for r in self._db.execute("PRAGMA foreign_key_check")]
        for oid, rel, n in self._db.execute("SELECT id, points, num_points FROM objects WHERE points IS NOT NULL"):
            try:
                pts, _ = read_ply(safe_child_path(self.root, rel, self.path))
                if len(pts) != n:
                    probs.append(f"object {oid}: {rel} holds {len(pts)} points, the row {n}")
            except InputError as exc:
                probs.append(f"object {oid}: {exc}")
        return probs
