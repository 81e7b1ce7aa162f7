"""Untrusted files never execute code (issue 10): a scan of the package's source for the calls that
can (pickle, ``torch.load``, ``yaml.load`` with an unsafe loader, ``np.load`` without
``allow_pickle=False``, ``eval``/``exec``), and SQL built only from constant text."""

from __future__ import annotations

import ast
from pathlib import Path

import aom_torch

PKG = Path(aom_torch.__file__).resolve().parent
SOURCES = sorted(p for p in PKG.rglob("*.py"))


def _name(node: ast.AST) -> str:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        return f"{_name(node.value)}.{node.attr}"
    return ""


def _calls():
    for path in SOURCES:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                yield path, node, _name(node.func)


def test_the_scan_sees_the_package():
    assert len(SOURCES) > 50 and any(n == "yaml.safe_load" for _, _, n in _calls())


def test_no_loader_that_runs_code():
    bad = []
    for path, node, name in _calls():
        where = f"{path.relative_to(PKG)}:{node.lineno}"
        if name in ("pickle.load", "pickle.loads", "torch.load", "yaml.load", "yaml.unsafe_load",
                    "yaml.full_load", "dill.load", "joblib.load", "eval", "exec", "marshal.loads"):
            bad.append(f"{where} {name}")
        if name in ("np.load", "numpy.load"):
            kw = {k.arg: k.value for k in node.keywords}
            if not (isinstance(kw.get("allow_pickle"), ast.Constant) and kw["allow_pickle"].value is False):
                bad.append(f"{where} np.load without allow_pickle=False")
    assert not bad, bad


def test_sql_text_is_never_built_from_values():
    """``execute``'s SQL is a literal, or an f-string whose parts are names of module constants /
    column lists built from literals — values always travel as parameters."""
    bad = []
    for path, node, name in _calls():
        if not name.endswith(("execute", "executemany")) or not node.args:
            continue
        sql = node.args[0]
        if isinstance(sql, ast.Constant):
            continue
        if isinstance(sql, ast.JoinedStr):
            for part in sql.values:
                if isinstance(part, ast.FormattedValue):
                    inner = part.value
                    ok = isinstance(inner, ast.Name) and (inner.id.isupper() or inner.id in ("sets", "marks", "cols",
                                                                                             "stmt"))
                    ok = ok or (isinstance(inner, ast.Name) and inner.id in ("APPLICATION_ID", "STORE_VERSION"))
                    if not ok:
                        bad.append(f"{path.relative_to(PKG)}:{node.lineno} formats {ast.unparse(inner)!r} into SQL")
            continue
        if isinstance(sql, ast.Name) and sql.id in ("stmt",):
            continue
        bad.append(f"{path.relative_to(PKG)}:{node.lineno} SQL from {ast.unparse(sql)!r}")
    assert not bad, bad
