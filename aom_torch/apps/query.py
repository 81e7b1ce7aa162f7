"""Attribute search in an attributed object map (dissertation §6.2.3, "Direct Object Search").

A text query such as ``"shiny clear bottle"`` or ``"wooden chair, not metal"`` is parsed into an
optional class and a list of (possibly negated) attributes, and every object of the map is scored
by how probable it is that it is what the query describes.

Stages:
    1. **Parse** (:func:`parse_query`): lower-case, split hyphens and punctuation, then match the
       longest phrase (up to three words) against the class names and aliases
       (:mod:`aom_torch.core.classes`), the map's attribute names and a table of synonyms
       (:data:`SYNONYMS`: ``wooden`` -> ``wood``, ``transparent`` -> ``clear``, ``grey`` -> ``gray``...).
       ``not``, ``no``, ``non``, ``without`` negate the next class or attribute term. Filler
       words (:data:`STOP_WORDS`) are skipped, a plural ``s`` is dropped when that gives a known
       word. Any other word is an error that lists the closest known words, or with
       ``lenient=True`` a warning, and the word is ignored.
    2. **Score** (:func:`score_objects`). Attributes are taken as independent given the object
       and the OAD value ``p_a`` (§4.3, eq. 4.8) as the probability that the object has
       attribute ``a``. For an object ``o``::

           log P(query | o) = log P(class | o) + sum_a log q_a(o)
           q_a = p_a for a requested attribute, 1 - p_a for a negated one

       ``P(class | o)`` is ``1 - class_eps`` when the named class equals the object's class and
       ``class_eps`` otherwise (the detector's class is trusted but not absolutely; a negated
       class swaps the two); with no class named the term is left out (uniform). The default
       ``class_eps = 0.001`` lets an object of another class outrank the named class only when
       the attribute evidence against every object of that class is overwhelming (two terms at
       the floor, 0.01 each, against two at 0.99 for the other object). The OAD is read
       through a symmetric noise channel: with probability ``1 - 2 eps`` it tells the truth and
       otherwise it is uninformative (1/2), so ``q_a <- eps + (1 - 2 eps) q_a`` lies in
       ``[eps, 1 - eps]``: one confident attribute never rules an object out entirely, and,
       unlike a clip, the score stays strictly increasing in every OAD value (two objects at
       0.002 and 0.004 for ``green`` are not tied). Objects without an OAD (stairways) get
       ``q_a = 0.5``.
    3. **Rank** by the joint log probability (ties: more observations first, then lower id).
       ``score`` is the per-term geometric mean ``exp(log P / n_terms)`` in [0, 1] (it does not
       change the order, and stays readable for long queries); ``joint`` is ``P`` itself.

Notes:
    The dissertation proposes the search (§6.2.3) but gives no scoring rule; the independent-
    attribute product here is the simplest probabilistic reading of its OADs. The class of an
    object is the detector's class (the map keeps no class distribution), hence the fixed
    ``class_eps`` rather than a probability per object.

>>> q = parse_query("shiny clear bottle", ["metal", "clear", "shiny"])
>>> q.class_name, [t.label for t in q.terms]
('bottle', ['shiny', 'clear'])
>>> [t.label for t in parse_query("non-metallic thing", ["metal"]).terms]
['not metal']
"""

from __future__ import annotations

import difflib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Optional, Sequence, Union

from aom_torch.core.classes import ALIASES, CLASSES
from aom_torch.core.errors import InputError, PathLike
from aom_torch.mapping.objects import AttributedObjectMap, ObjectModel

if TYPE_CHECKING:
    from aom_torch.apps.query_calibration import Calibration

__all__ = ["SYNONYMS", "STOP_WORDS", "NEGATIONS", "QueryTerm", "Query", "Match", "parse_query",
           "score_objects", "search", "load_map_any", "format_table", "matches_to_json"]

#: Words (and phrases) that name an attribute of the default vocabulary. Keys are lower case;
#: a synonym whose attribute is not in the map's vocabulary is not offered.
SYNONYMS: dict[str, str] = {
    # materials
    "metallic": "metal", "steel": "metal", "iron": "metal", "aluminium": "metal", "aluminum": "metal",
    "chrome": "metal", "plastics": "plastic", "fabric": "cloth", "textile": "cloth", "cotton": "cloth",
    "upholstered": "cloth", "glassy": "glass", "wooden": "wood", "timber": "wood", "woolen": "wool",
    "woollen": "wool", "knitted": "wool", "leathery": "leather",
    # shapes
    "flat": "2d_boxy", "2d boxy": "2d_boxy", "boxy": "3d_boxy", "3d boxy": "3d_boxy", "box shaped": "3d_boxy",
    "cuboid": "3d_boxy", "rounded": "round", "circular": "round", "spherical": "round",
    "cylindrical": "vertical_cylinder", "vertical cylinder": "vertical_cylinder",
    "upright cylinder": "vertical_cylinder", "horizontal cylinder": "horizontal_cylinder",
    # appearance
    "transparent": "clear", "see through": "clear", "translucent": "clear", "glossy": "shiny",
    "reflective": "shiny", "polished": "shiny", "lettering": "text", "writing": "text", "label": "text",
    "labelled": "text", "labeled": "text", "printed": "text",
    # parts
    "arm": "furniture_arm", "arms": "furniture_arm", "armrest": "furniture_arm", "armrests": "furniture_arm",
    "leg": "furniture_leg", "legs": "furniture_leg", "legged": "furniture_leg", "back": "furniture_back",
    "backrest": "furniture_back", "seat": "furniture_seat", "display": "screen",
    # colours (appendix A: six hue sectors, four value bins)
    "reddish": "red", "orange": "red", "yellowish": "yellow", "greenish": "green", "turquoise": "cyan",
    "teal": "cyan", "bluish": "blue", "purple": "magenta", "violet": "magenta", "pink": "magenta",
    "dark": "black", "grey": "gray", "greyish": "gray", "grayish": "gray", "pale": "light",
    "white": "bright", "vivid": "bright",
}
#: Filler words skipped by the parser.
STOP_WORDS: frozenset[str] = frozenset(
    "a an the and or with that which who is are has have having it its of made from looks look like "
    "thing things object objects something some any one in on find show me where".split())
#: Words that negate the next class or attribute term.
NEGATIONS: frozenset[str] = frozenset({"not", "no", "non", "without"})

_MAX_PHRASE = 3


@dataclass(frozen=True)
class QueryTerm:
    """One attribute of a query: ``attribute`` (a vocabulary name), ``negated``, and the words it came from."""

    attribute: str
    negated: bool = False
    words: str = ""

    @property
    def label(self) -> str:
        return f"not {self.attribute}" if self.negated else self.attribute


@dataclass(frozen=True)
class Query:
    """A parsed query: an optional class (maybe negated), attribute terms, ignored words."""

    text: str
    class_name: Optional[str] = None
    class_negated: bool = False
    terms: tuple[QueryTerm, ...] = ()
    ignored: tuple[str, ...] = ()

    @property
    def num_terms(self) -> int:
        return len(self.terms) + (self.class_name is not None)

    def describe(self) -> str:
        parts = []
        if self.class_name is not None:
            parts.append(("not " if self.class_negated else "") + self.class_name)
        parts += [t.label for t in self.terms]
        return " & ".join(parts) if parts else "(anything)"


@dataclass
class Match:
    """One ranked object.

    Attributes:
        rank: 1 = best.
        object_id, class_name: the map object.
        score: per-term geometric mean probability, in [0, 1].
        joint: ``P(query | object)`` (product of the terms).
        log_score: ``log joint``.
        center, size: world box, metres (None without a box).
        evidence: ``(label, q)`` per term: the probability each term contributed, worst first.
        observations: the object's observation count.
    """

    rank: int
    object_id: int
    class_name: str
    score: float
    joint: float
    log_score: float
    center: Optional[tuple[float, float, float]]
    size: Optional[tuple[float, float, float]]
    evidence: list[tuple[str, float]] = field(default_factory=list)
    observations: int = 0

    def to_json(self) -> dict[str, Any]:
        return {"rank": self.rank, "id": self.object_id, "class": self.class_name,
                "score": round(self.score, 6), "joint": float(f"{self.joint:.6g}"),
                "log_score": round(self.log_score, 6),
                "box": None if self.center is None else {"center": [round(v, 4) for v in self.center],
                                                          "size": [round(v, 4) for v in self.size]},
                "observations": self.observations,
                "evidence": {k: round(v, 4) for k, v in self.evidence}}


# ----------------------------------------------------------------------------------- parsing
def _vocabulary(attributes: Sequence[str], classes: Sequence[str]) -> dict[str, tuple[str, str]]:
    """Phrase -> (kind, canonical) for kind in {"class", "attribute"}."""
    vocab: dict[str, tuple[str, str]] = {}
    attrs = set(attributes)
    for a in attributes:
        vocab[a.lower()] = ("attribute", a)
        vocab[a.lower().replace("_", " ")] = ("attribute", a)
    for word, a in SYNONYMS.items():
        if a in attrs and word not in vocab:
            vocab[word] = ("attribute", a)
    for c in classes:
        vocab[c] = ("class", c)
    for alias, c in ALIASES.items():
        if c in classes:
            vocab[alias.replace("_", " ")] = ("class", c)
    if "tvmonitor" in classes:
        vocab.setdefault("tv monitor", ("class", "tvmonitor"))
        vocab.setdefault("television", ("class", "tvmonitor"))
    if "bottle" in classes:
        vocab.setdefault("flask", ("class", "bottle"))
    return vocab


def _tokens(text: str) -> list[str]:
    t = text.lower().replace("n't", " not").replace("'", "")
    t = re.sub(r"[^a-z0-9_]+", " ", t)   # hyphens, commas, quotes -> spaces ("non-metal" -> "non metal")
    return t.split()


def _lookup(vocab: dict, words: list[str]) -> Optional[tuple[str, str]]:
    phrase = " ".join(words)
    if phrase in vocab:
        return vocab[phrase]
    if len(words) == 1:
        w = words[0]
        for stem in (w[:-1] if w.endswith("s") else None, w[:-2] if w.endswith("es") else None):
            if stem and stem in vocab:
                return vocab[stem]
    return None


def parse_query(text: str, attributes: Sequence[str], classes: Sequence[str] = CLASSES,
                lenient: bool = False) -> Query:
    """Parse ``text`` against the class names and the attribute vocabulary.

    Args:
        text: e.g. ``"shiny clear bottle"``, ``"wooden chair, not metal"``, ``"sofa without arms"``.
        attributes: the attribute names of the map (its OAD order does not matter).
        classes: known class names (aliases from :data:`aom_torch.core.classes.ALIASES` are accepted).
        lenient: ignore unknown words (listed in ``Query.ignored``) instead of raising.
    Returns:
        The :class:`Query`; an attribute named twice is kept once (the last mention wins).
    Raises:
        InputError: an unknown word (the message lists close known words), two different
            classes, a negation with nothing after it, or nothing to search for.
    """
    if not isinstance(text, str):
        raise InputError(f"query must be text, got {type(text).__name__}")
    vocab = _vocabulary(attributes, classes)
    words = _tokens(text)
    cls: Optional[str] = None
    cls_neg = False
    terms: dict[str, QueryTerm] = {}
    ignored: list[str] = []
    negate = False
    i = 0
    while i < len(words):
        hit = None
        for n in range(min(_MAX_PHRASE, len(words) - i), 0, -1):
            hit = _lookup(vocab, words[i:i + n])
            if hit is not None:
                break
        w = words[i]
        if hit is None:
            if w in NEGATIONS:
                negate = True
                i += 1
                continue
            if w in STOP_WORDS:
                i += 1
                continue
            if lenient:
                ignored.append(w)
                i += 1
                continue
            close = difflib.get_close_matches(w, sorted(vocab), n=4, cutoff=0.6)
            hint = f"; did you mean {', '.join(close)}?" if close else \
                "; known words are class names and the map's attributes (see aom query --vocabulary)"
            raise InputError(f"query {text!r}: unknown word {w!r}{hint}")
        kind, name = hit
        phrase = " ".join(words[i:i + n])
        if kind == "class":
            if cls is not None and (cls != name or cls_neg != negate):
                raise InputError(f"query {text!r}: names two classes ({cls}, {name}); search for one at a time")
            cls, cls_neg = name, negate
        else:
            terms.pop(name, None)
            terms[name] = QueryTerm(name, negate, phrase)
        negate = False
        i += n
    if negate:
        raise InputError(f"query {text!r}: a negation ('not', 'no', 'non', 'without') needs a class or attribute after it")
    if cls is None and not terms:
        raise InputError(f"query {text!r}: names no class and no attribute")
    return Query(text, cls, cls_neg, tuple(terms.values()), tuple(ignored))


def vocabulary_words(attributes: Sequence[str], classes: Sequence[str] = CLASSES) -> dict[str, list[str]]:
    """Every accepted word or phrase per class and attribute (for ``aom query --vocabulary``)."""
    out: dict[str, list[str]] = {}
    for phrase, (_, name) in sorted(_vocabulary(attributes, classes).items()):
        out.setdefault(name, []).append(phrase)
    return out


# ----------------------------------------------------------------------------------- scoring
def _object_terms(obj: ObjectModel, query: Query, eps: float, class_eps: float,
                  calibration=None) -> list[tuple[str, float]]:
    out: list[tuple[str, float]] = []
    if query.class_name is not None:
        same = obj.class_name == query.class_name
        p = (1.0 - class_eps) if same != query.class_negated else class_eps
        out.append(((("not " if query.class_negated else "") + query.class_name), p))
    oad = obj.model.oad
    values = oad.as_dict() if oad is not None and oad.count > 0 else {}
    for t in query.terms:
        p = values.get(t.attribute)
        if p is not None and calibration is not None:
            p = calibration(t.attribute, min(max(float(p), 0.0), 1.0))
        q = 0.5 if p is None else (1.0 - p if t.negated else p)
        q = min(max(float(q), 0.0), 1.0)                 # an OAD is a mean of probabilities; guard anyway
        out.append((t.label, eps + (1.0 - 2.0 * eps) * q))
    return out


def score_objects(amap: AttributedObjectMap, query: Query, eps: float = 0.01, class_eps: float = 0.001,
                  top: Optional[int] = None, calibration: Union[None, "Calibration", PathLike] = None) -> list[Match]:
    """Rank the objects of ``amap`` for ``query`` (see the module docstring for the model).

    Args:
        eps: OAD noise: every attribute probability ``q`` becomes ``eps + (1 - 2 eps) q``,
            in ``[eps, 1 - eps]`` and strictly increasing in ``q`` (no ties at a clip).
        class_eps: probability that an object of another class is the named class.
        top: keep only the best ``top`` matches (None: all).
        calibration: optional per-attribute monotone map of OAD values to probabilities
            (:class:`aom_torch.apps.query_calibration.Calibration` or the path of its YAML file),
            applied to each OAD value before negation and the noise channel. None: the OAD
            value is used as it is (the default).
    Returns:
        Matches, best first, ranks 1..n.
    """
    if not 0 < eps < 0.5:
        raise InputError(f"eps must lie in (0, 0.5), got {eps}")
    if not 0 < class_eps < 0.5:
        raise InputError(f"class_eps must lie in (0, 0.5), got {class_eps}")
    if calibration is not None and not callable(calibration):
        from aom_torch.apps.query_calibration import load_calibration

        calibration = load_calibration(calibration)
    names = set(amap.attribute_names)
    for o in amap.objects:
        if o.model.oad is not None:
            names |= set(o.model.oad.names)
    missing = [t.attribute for t in query.terms if names and t.attribute not in names]
    if missing:
        raise InputError(f"the map has no attribute {', '.join(missing)}")
    n = max(query.num_terms, 1)
    rows = []
    for o in amap.objects:
        ev = _object_terms(o, query, eps, class_eps, calibration)
        logp = float(sum(math.log(q) for _, q in ev))
        box = o.current_box()
        rows.append((logp, o, ev, box))
    rows.sort(key=lambda r: (-r[0], -r[1].number_of_observations, r[1].id))
    if top is not None:
        rows = rows[:max(int(top), 0)]
    out = []
    for rank, (logp, o, ev, box) in enumerate(rows, 1):
        out.append(Match(rank, o.id, o.class_name, math.exp(logp / n), math.exp(logp), logp,
                         None if box is None else tuple(float(v) for v in box.center),
                         None if box is None else tuple(float(v) for v in box.size),
                         sorted(ev, key=lambda kv: kv[1]), o.number_of_observations))
    return out


# ----------------------------------------------------------------------------------- maps
def load_map_any(path: PathLike) -> AttributedObjectMap:
    """Load a map from ``map.db``, ``map.json`` or a folder holding one (``map.db`` preferred), without points."""
    p = Path(path)
    if p.is_dir():
        for name in ("map.db", "map.json"):
            if (p / name).is_file():
                p = p / name
                break
        else:
            raise InputError("folder holds no map.db or map.json", p)
    if not p.is_file():
        raise InputError("map file is missing", p)
    if p.suffix == ".json":
        return AttributedObjectMap.load_json(p, load_points=False)
    from aom_torch.mapping.store import MapStore

    with MapStore(p, readonly=True) as store:
        amap = store.load_map(load_points=False)
    return amap


def search(map_or_path: Union[AttributedObjectMap, PathLike], text: str, lenient: bool = False,
           top: Optional[int] = None, eps: float = 0.01, class_eps: float = 0.001,
           attributes: Optional[Sequence[str]] = None,
           calibration: Union[None, "Calibration", PathLike] = None) -> tuple[Query, list[Match]]:
    """Parse ``text`` and rank the objects of a map (an object or a path, see :func:`load_map_any`).

    ``attributes``: the vocabulary (default: the map's attribute names, else the configured
    default list). ``calibration``: see :func:`score_objects`.
    """
    amap = map_or_path if isinstance(map_or_path, AttributedObjectMap) else load_map_any(map_or_path)
    if attributes is None:
        attributes = amap.attribute_names or next((o.model.oad.names for o in amap.objects if o.model.oad), ())
    if not attributes:
        from aom_torch.config import Config

        attributes = Config().general.attributes
    query = parse_query(text, attributes, lenient=lenient)
    return query, score_objects(amap, query, eps, class_eps, top, calibration)


# ----------------------------------------------------------------------------------- output
def _fmt_vec(v: Optional[Sequence[float]]) -> str:
    return "-" if v is None else "(" + ", ".join(f"{x:.2f}" for x in v) + ")"


def format_table(query: Query, matches: Sequence[Match]) -> str:
    """A plain-text ranked table: rank, id, class, score, centre, size, deciding attributes."""
    head = ["rank", "id", "class", "score", "centre (m)", "size (m)", "deciding terms (probability)"]
    rows = [[str(m.rank), str(m.object_id), m.class_name, f"{m.score:.3f}", _fmt_vec(m.center), _fmt_vec(m.size),
             ", ".join(f"{k} {v:.2f}" for k, v in m.evidence) or "-"] for m in matches]
    widths = [max(len(r[i]) for r in [head] + rows) for i in range(len(head))]
    lines = [f"query: {query.describe()}" + (f"   (ignored: {', '.join(query.ignored)})" if query.ignored else "")]
    lines.append("  ".join(h.ljust(w) for h, w in zip(head, widths)).rstrip())
    lines += ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    if not rows:
        lines.append("(the map has no objects)")
    return "\n".join(lines)


def matches_to_json(query: Query, matches: Sequence[Match]) -> str:
    doc = {"query": query.text, "class": query.class_name, "class_negated": query.class_negated,
           "terms": [{"attribute": t.attribute, "negated": t.negated, "words": t.words} for t in query.terms],
           "ignored": list(query.ignored), "results": [m.to_json() for m in matches]}
    return json.dumps(doc, indent=1)

