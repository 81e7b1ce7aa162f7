"""Place categorization from attributed objects: bags of attributes and naive Bayes (appendix A).

Stages (dissertation, appendix A.2):

1. every object seen in a place - a detection of one image, or an object model of the map - is
   a class and ``K`` attribute probabilities (:class:`PlaceBag` holds them for one place);
2. attributes are binarised (``p >= 0.5``, the SVM threshold 0 of [10]) or kept as expected
   counts, and pooled into word counts over one of the seven dictionaries of Table A.2
   (:data:`DICTIONARIES`: object classes only; all / regular / colour attributes without objects;
   all / regular / colour object-attribute pairs);
3. a naive Bayes classifier (multinomial by default, or Bernoulli) with Laplace smoothing gives
   the place of maximum posterior (:class:`NaiveBayes`, :class:`PlaceClassifier`);
4. :func:`score_predictions` gives the per-place precision and recall, their averages and the
   overall accuracy of Table A.2; :func:`random_baseline` and :func:`class_biased_baseline` the
   expected scores of random and class-biased labelling.

Notes:
    The appendix classified single images of ImageCLEF 2012, with 64 attributes of [10] plus 10
    HSV colours (74) and six VOC detector classes; here the attributes are the 20 of Table 1.1
    plus the same 10 colours (``cfg.general.attributes``), and the "objects" words are the
    detector's classes (``cfg.general.classes``: the five VOC classes and ``stairway``, found
    from depth), because that is what a robot detects. Beyond the appendix, a bag can hold
    the objects of an attributed object map - each object once, with its OAD - instead of one
    image's detections (:func:`bag_from_map`, :func:`observe_room`).

    A classifier is saved as ``NAME.npz`` (counts and log-probabilities) plus ``NAME.yaml``
    (dictionary, places, settings), loaded with ``allow_pickle=False`` and a safe YAML loader.

>>> d = make_dictionary("pairs", classes=("chair", "sofa"), regular=("wood",), colour=("red",))
>>> d.words
('chair:wood', 'chair:red', 'sofa:wood', 'sofa:red')
>>> bag = PlaceBag(("chair", "chair", "sofa"), np.array([[0.9, 0.2], [0.7, 0.6], [0.1, 0.8]]), ("wood", "red"))
>>> d.counts(bag).tolist()
[2.0, 1.0, 0.0, 1.0]
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Literal, Optional, Sequence

import numpy as np

from aom_torch.core.errors import InputError, ModelFileError, PathLike

if TYPE_CHECKING:  # pragma: no cover
    from aom_torch.config import Config

__all__ = [
    "DICTIONARIES", "TRIAL_NAMES", "Dictionary", "make_dictionary", "PlaceBag", "bag_from_map",
    "NaiveBayes", "ObjectAttributeNB", "PlaceClassifier", "PlaceScores", "confusion_matrix", "score_predictions",
    "random_baseline", "class_biased_baseline", "RoomObservations", "observe_room",
]

DictionaryKind = Literal["objects", "attributes", "regular", "colour", "pairs", "regular_pairs", "colour_pairs"]

DICTIONARIES: tuple[str, ...] = ("objects", "attributes", "regular", "colour", "pairs", "regular_pairs",
                                 "colour_pairs")
"""The seven dictionaries (trials) of Table A.2, in its order."""

TRIAL_NAMES: dict[str, str] = {
    "objects": "1 Objects only",
    "attributes": "2 All attributes w/o objects",
    "regular": "3 Regular attributes w/o objects",
    "colour": "4 Color attributes w/o objects",
    "pairs": "5 All object-attribute pairs",
    "regular_pairs": "6 Regular object-attribute pairs",
    "colour_pairs": "7 Color object-attribute pairs",
}
"""Row names of Table A.2 (the keys of ``table_a_2_place_categorization`` in seed-tables.json)."""

FORMAT = "aom_torch.places"
OA_FORMAT = "aom_torch.places_oa"
VERSION = 1


def _default_names() -> tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]]:
    from aom_torch.config import ATTRIBUTES_TABLE_1_1, COLOUR_ATTRIBUTES
    from aom_torch.core.classes import CLASSES

    return tuple(CLASSES), tuple(ATTRIBUTES_TABLE_1_1), tuple(COLOUR_ATTRIBUTES)


# ---------------------------------------------------------------------------------------------- bags


@dataclass
class PlaceBag:
    """The objects observed in one place (one image, or one map).

    Attributes:
        classes: ``(N,)`` class name of every object.
        probs: ``(N, K)`` attribute probabilities in [0, 1]; a NaN row (e.g. a stairway, which has
            parameters instead of an OAD) contributes its class word only.
        attributes: the ``K`` attribute names, the column order of ``probs``.
    """

    classes: tuple[str, ...]
    probs: np.ndarray
    attributes: tuple[str, ...]

    def __post_init__(self) -> None:
        self.classes = tuple(str(c) for c in self.classes)
        self.attributes = tuple(self.attributes)
        p = np.asarray(self.probs, dtype=np.float64)
        if p.size == 0:
            p = p.reshape(len(self.classes), len(self.attributes))
        if p.ndim != 2 or p.shape != (len(self.classes), len(self.attributes)):
            raise InputError(f"probs: expected shape ({len(self.classes)}, {len(self.attributes)}) "
                             f"(objects, attributes), got {p.shape}")
        finite = p[np.isfinite(p)]
        if finite.size and (finite.min() < 0 or finite.max() > 1):
            raise InputError("probs: attribute probabilities must lie in [0, 1]")
        self.probs = p

    def __len__(self) -> int:
        return len(self.classes)

    @classmethod
    def empty(cls, attributes: Sequence[str]) -> "PlaceBag":
        """A place where nothing was detected."""
        return cls((), np.zeros((0, len(attributes))), tuple(attributes))


def bag_from_map(path: PathLike, attributes: Optional[Sequence[str]] = None, all_objects: bool = False) -> PlaceBag:
    """The objects of a map (``map.json`` or its folder, DESIGN.md format) as one bag.

    Args:
        path: ``OUT/map.json`` or ``OUT``.
        attributes: column order (default: the configuration's 30 attributes); attributes an
            object lacks are NaN.
        all_objects: also objects marked ``"modeled": false`` (written by ``aom map --all``).
    """
    import json

    p = Path(path)
    if p.is_dir():
        p = p / "map.json"
    if not p.is_file():
        raise InputError("no map.json here", p)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"not a readable map.json ({exc})", p) from None
    if not isinstance(doc, dict) or not isinstance(doc.get("objects"), list):
        raise InputError("expected an object with an 'objects' list", p)
    if attributes is None:
        _, reg, col = _default_names()
        attributes = reg + col
    attributes = tuple(attributes)
    classes, rows = [], []
    for i, o in enumerate(doc["objects"]):
        if not isinstance(o, dict) or not isinstance(o.get("class"), str):
            raise InputError(f"objects[{i}]: expected an object with a 'class' string", p)
        if not all_objects and o.get("modeled") is False:
            continue
        a = o.get("attributes") or {}
        if not isinstance(a, dict):
            raise InputError(f"objects[{i}].attributes: expected a mapping of name to value", p)
        try:
            rows.append([float(a[n]) if n in a else np.nan for n in attributes])
        except (TypeError, ValueError):
            raise InputError(f"objects[{i}].attributes: values must be numbers", p) from None
        classes.append(o["class"])
    try:
        return PlaceBag(tuple(classes), np.array(rows, dtype=np.float64).reshape(len(classes), len(attributes)),
                        attributes)
    except InputError as exc:
        raise InputError(str(exc), p) from None


# ---------------------------------------------------------------------------------------------- dictionaries


@dataclass(frozen=True)
class Dictionary:
    """The words of one trial and how a bag is counted over them.

    Attributes:
        kind: one of :data:`DICTIONARIES`.
        classes: object classes (``objects`` and ``*pairs`` words).
        attributes: attributes used (all, regular or colour ones); empty for ``objects``.
        threshold: an attribute is present when its probability is ``>= threshold``.
        mode: ``"binary"`` (threshold; the appendix) or ``"expected"`` (probabilities summed:
            expected counts).
    """

    kind: str
    classes: tuple[str, ...]
    attributes: tuple[str, ...]
    threshold: float = 0.5
    mode: Literal["binary", "expected"] = "binary"

    def __post_init__(self) -> None:
        if self.kind not in DICTIONARIES:
            raise InputError(f"dictionary kind: unknown {self.kind!r}; choose from {list(DICTIONARIES)}")
        if self.mode not in ("binary", "expected"):
            raise InputError(f"dictionary mode: must be 'binary' or 'expected', got {self.mode!r}")
        if not 0.0 < float(self.threshold) <= 1.0:
            raise InputError(f"dictionary threshold: must lie in (0, 1], got {self.threshold}")
        if len(set(self.classes)) != len(self.classes) or len(set(self.attributes)) != len(self.attributes):
            raise InputError("dictionary: class and attribute names must be distinct")
        if self.kind != "objects" and not self.attributes:
            raise InputError(f"dictionary {self.kind!r}: needs at least one attribute")
        if self.kind in ("objects", "pairs", "regular_pairs", "colour_pairs") and not self.classes:
            raise InputError(f"dictionary {self.kind!r}: needs at least one class")

    @property
    def uses_classes(self) -> bool:
        return self.kind == "objects" or self.kind.endswith("pairs")

    @property
    def words(self) -> tuple[str, ...]:
        """Word names: ``chair``, ``wood``, or ``chair:wood`` (class-major for pairs)."""
        if self.kind == "objects":
            return self.classes
        if not self.uses_classes:
            return self.attributes
        return tuple(f"{c}:{a}" for c in self.classes for a in self.attributes)

    def __len__(self) -> int:
        return len(self.words)

    def counts(self, bag: PlaceBag) -> np.ndarray:
        """``(V,)`` float64 word counts of one bag."""
        onehot = np.zeros((len(bag), len(self.classes)))
        if self.uses_classes and len(bag):
            index = {c: i for i, c in enumerate(self.classes)}
            bad = sorted({c for c in bag.classes if c not in index})
            if bad:
                raise InputError(f"bag: class(es) {bad} are not in the dictionary's classes {list(self.classes)}")
            onehot[np.arange(len(bag)), [index[c] for c in bag.classes]] = 1.0
        if self.kind == "objects":
            return onehot.sum(axis=0)
        missing = [a for a in self.attributes if a not in bag.attributes]
        if missing:
            raise InputError(f"bag: lacks attribute(s) {missing} of the {self.kind!r} dictionary")
        cols = [bag.attributes.index(a) for a in self.attributes]
        p = bag.probs[:, cols]
        if self.mode == "binary":
            x = (np.nan_to_num(p, nan=0.0) >= self.threshold).astype(np.float64)
        else:
            x = np.nan_to_num(p, nan=0.0)
        if not self.uses_classes:
            return x.sum(axis=0)
        return (onehot.T @ x).reshape(-1)

    def matrix(self, bags: Sequence[PlaceBag]) -> np.ndarray:
        """``(M, V)`` word counts of ``M`` bags."""
        if not len(bags):
            return np.zeros((0, len(self)))
        return np.stack([self.counts(b) for b in bags])

    def describe(self) -> dict:
        return {"kind": self.kind, "classes": list(self.classes), "attributes": list(self.attributes),
                "threshold": float(self.threshold), "mode": self.mode}


def make_dictionary(kind: str, classes: Optional[Sequence[str]] = None, regular: Optional[Sequence[str]] = None,
                    colour: Optional[Sequence[str]] = None, threshold: float = 0.5,
                    mode: Literal["binary", "expected"] = "binary") -> Dictionary:
    """One of the seven dictionaries of Table A.2.

    Args:
        kind: ``objects`` (classes only), ``attributes`` / ``regular`` / ``colour`` (attributes
            pooled without their objects), ``pairs`` / ``regular_pairs`` / ``colour_pairs``
            (object-attribute pairs).
        classes: object classes (default: the six detector classes, ``core.classes.CLASSES``).
        regular: regular attributes (default: the 20 of Table 1.1).
        colour: colour attributes (default: the 10 HSV ones of appendix A).
        threshold, mode: see :class:`Dictionary`.

    >>> [len(make_dictionary(k)) for k in DICTIONARIES]
    [6, 30, 20, 10, 180, 120, 60]
    """
    c0, r0, k0 = _default_names()
    classes = tuple(c0 if classes is None else classes)
    regular = tuple(r0 if regular is None else regular)
    colour = tuple(k0 if colour is None else colour)
    if kind not in DICTIONARIES:
        raise InputError(f"dictionary kind: unknown {kind!r}; choose from {list(DICTIONARIES)}")
    attrs = {"objects": (), "attributes": regular + colour, "regular": regular, "colour": colour,
             "pairs": regular + colour, "regular_pairs": regular, "colour_pairs": colour}[kind]
    return Dictionary(kind, classes, attrs, threshold, mode)


# ---------------------------------------------------------------------------------------------- naive Bayes


def _log_prior(class_count: np.ndarray, fit_prior: bool) -> np.ndarray:
    """log P(place): from the training counts, or uniform without ``fit_prior``."""
    if not fit_prior:
        return np.full(len(class_count), -np.log(len(class_count)))
    with np.errstate(divide="ignore"):
        return np.log(class_count) - np.log(class_count.sum())


@dataclass
class NaiveBayes:
    """Naive Bayes over word counts with Laplace (additive) smoothing.

    ``multinomial``: ``P(w | c) = (N_cw + alpha) / (N_c + alpha V)`` and
    ``log P(c | x) = log P(c) + sum_w x_w log P(w | c) + const`` (a bag of words);
    ``bernoulli``: a word is present or absent (``x_w > 0``),
    ``P(w present | c) = (D_cw + alpha) / (D_c + 2 alpha)``, absent words count too.
    The prior is the training frequency of each place (``fit_prior``) or uniform; a place with
    no training bag has prior 0 and is never predicted.

    Attributes (after :meth:`fit`):
        class_count: ``(P,)`` training bags per place.
        feature_count: ``(P, V)`` summed counts (multinomial) or bags with the word (Bernoulli).
        class_log_prior: ``(P,)``; feature_log_prob: ``(P, V)`` log ``P(w | c)``.
    """

    model: Literal["multinomial", "bernoulli"] = "multinomial"
    alpha: float = 1.0
    fit_prior: bool = True
    class_count: Optional[np.ndarray] = field(default=None, repr=False)
    feature_count: Optional[np.ndarray] = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.model not in ("multinomial", "bernoulli"):
            raise InputError(f"naive Bayes model: must be 'multinomial' or 'bernoulli', got {self.model!r}")
        if not float(self.alpha) > 0:
            raise InputError(f"naive Bayes alpha: Laplace smoothing needs alpha > 0, got {self.alpha}")

    @property
    def fitted(self) -> bool:
        return self.class_count is not None

    def _check_x(self, X: np.ndarray, name: str = "X") -> np.ndarray:
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2:
            raise InputError(f"{name}: expected (M, V) word counts, got shape {X.shape}")
        if not np.all(np.isfinite(X)) or (X.size and X.min() < 0):
            raise InputError(f"{name}: word counts must be finite and non-negative")
        if self.fitted and X.shape[1] != self.feature_count.shape[1]:
            raise InputError(f"{name}: expected {self.feature_count.shape[1]} words, got {X.shape[1]}")
        return X

    def fit(self, X: np.ndarray, y: np.ndarray, n_classes: Optional[int] = None) -> "NaiveBayes":
        """Fit on ``X`` ``(M, V)`` counts and ``y`` ``(M,)`` integer places in ``[0, n_classes)``."""
        self.class_count = self.feature_count = None
        X = self._check_x(X)
        y = np.asarray(y)
        if y.shape != (X.shape[0],) or X.shape[0] == 0:
            raise InputError(f"y: expected ({X.shape[0]},) labels for {X.shape[0]} bags (at least one), got {y.shape}")
        if not np.issubdtype(y.dtype, np.integer):
            raise InputError(f"y: labels must be integers, got {y.dtype}")
        n = int(y.max()) + 1 if n_classes is None else int(n_classes)
        if y.min() < 0 or y.max() >= n:
            raise InputError(f"y: labels must lie in [0, {n}), got [{y.min()}, {y.max()}]")
        onehot = np.zeros((len(y), n))
        onehot[np.arange(len(y)), y] = 1.0
        if self.model == "bernoulli":
            X = (X > 0).astype(np.float64)
        self.class_count = onehot.sum(axis=0)
        self.feature_count = onehot.T @ X
        return self

    @property
    def class_log_prior(self) -> np.ndarray:
        self._need_fit()
        return _log_prior(self.class_count, self.fit_prior)

    @property
    def feature_log_prob(self) -> np.ndarray:
        self._need_fit()
        a = float(self.alpha)
        if self.model == "multinomial":
            num = self.feature_count + a
            return np.log(num) - np.log(num.sum(axis=1, keepdims=True))
        return np.log(self.feature_count + a) - np.log(self.class_count[:, None] + 2 * a)

    def _need_fit(self) -> None:
        if not self.fitted:
            raise InputError("naive Bayes: not fitted (call fit or load first)")

    def joint_log_likelihood(self, X: np.ndarray) -> np.ndarray:
        """``(M, P)`` ``log P(c) + log P(x | c)`` (up to a constant per bag)."""
        self._need_fit()
        X = self._check_x(X)
        flp = self.feature_log_prob
        if self.model == "multinomial":
            return X @ flp.T + self.class_log_prior
        b = (X > 0).astype(np.float64)
        a = float(self.alpha)
        neg = (np.log(self.class_count[:, None] - self.feature_count + a)
               - np.log(self.class_count[:, None] + 2 * a))  # log(1 - P(w present | c))
        return b @ (flp - neg).T + neg.sum(axis=1) + self.class_log_prior

    def predict_log_proba(self, X: np.ndarray) -> np.ndarray:
        """``(M, P)`` normalised log posteriors."""
        j = self.joint_log_likelihood(X)
        m = j.max(axis=1, keepdims=True)
        return j - (m + np.log(np.exp(j - m).sum(axis=1, keepdims=True)))

    def predict(self, X: np.ndarray) -> np.ndarray:
        """``(M,)`` place of maximum posterior (the first one on ties)."""
        return np.argmax(self.joint_log_likelihood(X), axis=1)


# --------------------------------------------------------------------------------------------- objects, then attributes


@dataclass
class ObjectAttributeNB:
    """Naive Bayes with one term per *object*: its class, then its attributes given the class.

    The bag-of-words models above count every present attribute of an object as a separate
    word. With a pair dictionary an object with ``m`` present attributes adds ``m`` words of its
    class, so the object evidence is weighted by how many attributes happened to pass the
    threshold, a stairway (no OAD) adds no word at all, and the 20-30 correlated attribute
    words of an object outvote its one class word. This model instead gives place ``c`` the
    score ::

        log P(c) + sum_o [ u log P(class_o | c)
                           + w sum_a ( p_oa log theta_{c,g(o),a} + (1 - p_oa) log(1 - theta_{c,g(o),a}) ) ]

    * ``P(class | c)``: the multinomial over class words of the ``objects`` dictionary, Laplace
      ``alpha`` (the same as :class:`NaiveBayes` on that dictionary); ``u = 1`` for the
      dictionaries with objects (``objects`` and ``*pairs``), ``u = 0`` for the ones without;
    * attributes are Bernoulli with *soft* evidence: ``p_oa`` is the object's probability (one
      detection) or its OAD value (a map object, the mean over its views), so a map object
      counts once with its mean per-view evidence (the soft log-likelihood is linear in
      ``p``); ``mode="binary"`` uses ``p_oa >= threshold`` instead; an object without an OAD
      (a stairway, NaN) contributes its class term only;
    * ``g(o)`` is the object's class for pair dictionaries (attributes given class and place)
      and one group for the pooled ones; ``theta_{c,g,a} = (S + beta mu_{g,a}) / (n + beta)``:
      summed evidence ``S`` over ``n`` training objects of group ``g`` in place ``c``, shrunk
      towards ``mu_{g,a}``, the group's Laplace-smoothed mean over all places;
    * ``w`` (``attribute_weight``) tempers the attribute terms, which naive Bayes would
      otherwise count as independent although an object's attributes are strongly correlated;
      ``w = 0`` on a pair dictionary is exactly the objects-only classifier. ``w`` is a model
      choice, to be made by cross-validation on training data.

    Attributes (after :meth:`fit`): ``class_count (P,)`` training bags per place,
    ``object_count (P, C)`` objects per place and class, ``attr_sum (P, G, K)`` summed evidence,
    ``attr_n (P, G)`` objects with an OAD. Saved as ``NAME.npz`` (these counts) plus ``NAME.yaml``
    (:meth:`save` / :meth:`load`, no pickles).

    >>> bags = [PlaceBag(("chair",), np.array([[0.9]]), ("wood",)), PlaceBag(("chair",), np.array([[0.1]]), ("wood",))]
    >>> m = ObjectAttributeNB(make_dictionary("pairs", classes=("chair",), regular=("wood",), colour=()), 1.0)
    >>> m.fit(bags, ["dining", "office"]).predict([PlaceBag(("chair",), np.array([[0.8]]), ("wood",))])
    ['dining']
    """

    dictionary: Dictionary
    attribute_weight: float = 1.0
    alpha: float = 1.0
    beta: float = 2.0
    fit_prior: bool = True
    places: tuple[str, ...] = ()
    class_count: Optional[np.ndarray] = field(default=None, repr=False)
    object_count: Optional[np.ndarray] = field(default=None, repr=False)
    attr_sum: Optional[np.ndarray] = field(default=None, repr=False)
    attr_n: Optional[np.ndarray] = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not float(self.attribute_weight) >= 0 or not np.isfinite(self.attribute_weight):
            raise InputError(f"attribute_weight: must be finite and >= 0, got {self.attribute_weight}")
        if not float(self.alpha) > 0:
            raise InputError(f"alpha: Laplace smoothing needs alpha > 0, got {self.alpha}")
        if not float(self.beta) > 0:
            raise InputError(f"beta: the shrinkage strength must be > 0, got {self.beta}")

    @property
    def uses_class_term(self) -> bool:
        return self.dictionary.uses_classes

    @property
    def per_class(self) -> bool:
        return self.dictionary.kind.endswith("pairs")

    def _groups(self, bag: PlaceBag) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Class index, attribute group and ``(N, K)`` evidence (NaN rows: no OAD) of a bag's objects."""
        d = self.dictionary
        index = {c: i for i, c in enumerate(d.classes)}
        if d.uses_classes:
            bad = sorted({c for c in bag.classes if c not in index})
            if bad:
                raise InputError(f"bag: class(es) {bad} are not in the dictionary's classes {list(d.classes)}")
        cls = np.array([index.get(c, -1) for c in bag.classes], np.int64)
        grp = cls if self.per_class else np.zeros(len(bag), np.int64)
        if not d.attributes:
            return cls, grp, np.zeros((len(bag), 0))
        missing = [a for a in d.attributes if a not in bag.attributes]
        if missing:
            raise InputError(f"bag: lacks attribute(s) {missing} of the {d.kind!r} dictionary")
        p = bag.probs[:, [bag.attributes.index(a) for a in d.attributes]]
        if d.mode == "binary":
            p = np.where(np.isfinite(p), (np.nan_to_num(p, nan=0.0) >= d.threshold).astype(np.float64), np.nan)
        return cls, grp, p

    @property
    def fitted(self) -> bool:
        return self.class_count is not None

    def fit(self, bags: Sequence[PlaceBag], labels: Sequence[str], places: Optional[Sequence[str]] = None,
            attribute_bags: Optional[Sequence[PlaceBag]] = None,
            attribute_labels: Optional[Sequence[str]] = None) -> "ObjectAttributeNB":
        """Fit on bags (images or maps) and their place names; ``places`` fixes the place order.

        ``attribute_bags`` (with ``attribute_labels``): fit the attribute probabilities on these
        bags instead, e.g. the training *maps*, where each physical object counts once with its
        OAD, while the prior and the class term come from ``bags`` (e.g. the training images). The
        detections of one object in consecutive frames are not independent draws; counted as
        such, ``beta`` would be negligible and ``theta`` would fit the few training objects.
        """
        labels = [str(v) for v in labels]
        if len(labels) != len(bags) or not bags:
            raise InputError(f"labels: expected one label per bag ({len(bags)}, at least one), got {len(labels)}")
        self.places = tuple(sorted(set(labels)) if places is None else places)
        if attribute_bags is None:
            attribute_bags, attribute_labels = bags, labels
        attribute_labels = [str(v) for v in (attribute_labels if attribute_labels is not None else ())]
        if len(attribute_labels) != len(attribute_bags):
            raise InputError(f"attribute_labels: expected one label per attribute bag ({len(attribute_bags)}), "
                             f"got {len(attribute_labels)}")
        unknown = sorted((set(labels) | set(attribute_labels)) - set(self.places))
        if unknown:
            raise InputError(f"labels: place(s) {unknown} are not in places {list(self.places)}")
        P, C, K = len(self.places), len(self.dictionary.classes), len(self.dictionary.attributes)
        G = C if self.per_class else 1
        cc, oc = np.zeros(P), np.zeros((P, max(C, 1)))
        s, n = np.zeros((P, G, K)), np.zeros((P, G))
        for bag, lab in zip(bags, labels):
            c = self.places.index(lab)
            cc[c] += 1
            cls, _, _ = self._groups(bag)
            if self.uses_class_term and len(bag):
                np.add.at(oc[c], cls, 1.0)
        for bag, lab in zip(attribute_bags, attribute_labels):
            _, grp, p = self._groups(bag)
            if K and len(bag):
                c = self.places.index(lab)
                ok = np.all(np.isfinite(p), axis=1) & (grp >= 0)
                np.add.at(s[c], grp[ok], p[ok])
                np.add.at(n[c], grp[ok], 1.0)
        self.class_count, self.object_count, self.attr_sum, self.attr_n = cc, oc, s, n
        return self

    def _need_fit(self) -> None:
        if not self.fitted:
            raise InputError("object-attribute naive Bayes: not fitted (call fit first)")

    @property
    def class_log_prior(self) -> np.ndarray:
        self._need_fit()
        return _log_prior(self.class_count, self.fit_prior)

    @property
    def object_log_prob(self) -> np.ndarray:
        """``(P, C)`` log ``P(class | place)``, Laplace ``alpha``."""
        self._need_fit()
        num = self.object_count + float(self.alpha)
        return np.log(num) - np.log(num.sum(axis=1, keepdims=True))

    @property
    def theta(self) -> np.ndarray:
        """``(P, G, K)`` ``P(attribute | group, place)``, shrunk towards the group's mean over places."""
        self._need_fit()
        mu = (self.attr_sum.sum(axis=0) + 1.0) / (self.attr_n.sum(axis=0)[:, None] + 2.0)  # (G, K), Laplace
        b = float(self.beta)
        return (self.attr_sum + b * mu[None]) / (self.attr_n[:, :, None] + b)

    def joint_log_likelihood(self, bags: Sequence[PlaceBag]) -> np.ndarray:
        """``(M, P)`` ``log P(c) + log P(bag | c)`` (up to a constant per bag)."""
        self._need_fit()
        prior, olp = self.class_log_prior, self.object_log_prob
        w = float(self.attribute_weight)
        K = len(self.dictionary.attributes)
        if K and w > 0:
            th = self.theta
            lt, l1t = np.log(th), np.log1p(-th)  # (P, G, K)
        out = np.zeros((len(bags), len(prior)))
        for m, bag in enumerate(bags):
            j = prior.copy()
            if len(bag):
                cls, grp, p = self._groups(bag)
                if self.uses_class_term:
                    j = j + olp[:, cls].sum(axis=1)
                if K and w > 0:
                    ok = np.all(np.isfinite(p), axis=1) & (grp >= 0)
                    if ok.any():
                        q, g = p[ok], grp[ok]
                        j = j + w * (np.einsum("ok,pok->p", q, lt[:, g]) + np.einsum("ok,pok->p", 1 - q, l1t[:, g]))
            out[m] = j
        return out

    def predict_log_proba(self, bags: Sequence[PlaceBag]) -> np.ndarray:
        """``(M, P)`` normalised log posteriors."""
        j = self.joint_log_likelihood(bags)
        mx = j.max(axis=1, keepdims=True)
        return j - (mx + np.log(np.exp(j - mx).sum(axis=1, keepdims=True)))

    def predict_index(self, bags: Sequence[PlaceBag]) -> np.ndarray:
        """``(M,)`` indices into :attr:`places` (the first one on ties)."""
        return np.argmax(self.joint_log_likelihood(bags), axis=1)

    def predict(self, bags: Sequence[PlaceBag]) -> list[str]:
        return [self.places[i] for i in self.predict_index(bags)]

    def save(self, path: PathLike) -> tuple[Path, Path]:
        """Write ``path.npz`` (counts) and ``path.yaml`` (dictionary, places, settings); ``path`` without suffix."""
        self._need_fit()
        meta = {"format": OA_FORMAT, "version": VERSION, "places": list(self.places),
                "dictionary": self.dictionary.describe(),
                "object_attribute_nb": {"attribute_weight": float(self.attribute_weight), "alpha": float(self.alpha),
                                        "beta": float(self.beta), "fit_prior": bool(self.fit_prior)}}
        return _write_model(path, meta, class_count=self.class_count, object_count=self.object_count,
                            attr_sum=self.attr_sum, attr_n=self.attr_n)

    @classmethod
    def load(cls, path: PathLike) -> "ObjectAttributeNB":
        """Read a model written by :meth:`save` (no pickles, safe YAML)."""
        npz, yml, meta = _read_model_meta(path, OA_FORMAT, "object-attribute place classifier")
        try:
            d, m = meta["dictionary"], meta["object_attribute_nb"]
            dictionary = _dictionary_from(d)
            model = cls(dictionary, float(m["attribute_weight"]), float(m["alpha"]), float(m["beta"]),
                        bool(m["fit_prior"]), tuple(str(p) for p in meta["places"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelFileError(f"missing or bad key {exc}", yml) from None
        except InputError as exc:
            raise ModelFileError(str(exc), yml) from None
        try:
            with np.load(npz, allow_pickle=False) as z:
                arrays = {k: np.asarray(z[k], np.float64)
                          for k in ("class_count", "object_count", "attr_sum", "attr_n")}
        except (OSError, KeyError, ValueError) as exc:
            raise ModelFileError(f"not a readable classifier npz ({exc})", npz) from None
        P, C, K = len(model.places), len(dictionary.classes), len(dictionary.attributes)
        G = C if model.per_class else 1
        want = {"class_count": (P,), "object_count": (P, max(C, 1)), "attr_sum": (P, G, K), "attr_n": (P, G)}
        bad = {k: a.shape for k, a in arrays.items() if a.shape != want[k]}
        if bad:
            raise ModelFileError(f"arrays have shapes {bad}; expected {({k: want[k] for k in bad})}", npz)
        model.class_count, model.object_count = arrays["class_count"], arrays["object_count"]
        model.attr_sum, model.attr_n = arrays["attr_sum"], arrays["attr_n"]
        return model


# ------------------------------------------------------------------------------------- model files


def _model_paths(path: PathLike) -> tuple[Path, Path]:
    """``path.npz`` and ``path.yaml`` (``path`` with or without one of those suffixes)."""
    stem = Path(path)
    if stem.suffix in (".npz", ".yaml"):
        stem = stem.with_suffix("")
    return stem.with_suffix(".npz"), stem.with_suffix(".yaml")


def _write_model(path: PathLike, meta: dict, **arrays: np.ndarray) -> tuple[Path, Path]:
    """The arrays to ``path.npz`` (written to a temporary file, then moved) and ``meta`` to ``path.yaml``."""
    import yaml

    npz, yml = _model_paths(path)
    npz.parent.mkdir(parents=True, exist_ok=True)
    tmp = npz.with_name(npz.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, npz)
    yml.write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")
    return npz, yml


def _read_model_meta(path: PathLike, fmt: str, what: str) -> tuple[Path, Path, dict]:
    """The two files of a model written by :func:`_write_model` and its checked YAML (format ``fmt``, :data:`VERSION`)."""
    import yaml

    npz, yml = _model_paths(path)
    for f in (npz, yml):
        if not f.is_file():
            raise ModelFileError(f"{what} file missing", f)
    try:
        meta = yaml.safe_load(yml.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ModelFileError(f"not readable YAML ({str(exc).splitlines()[0]})", yml) from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        article = "an" if what[0] in "aeiou" else "a"
        raise ModelFileError(f"not {article} {what} (format must be {fmt!r})", yml)
    if meta.get("version") != VERSION:
        raise ModelFileError(f"unsupported version {meta.get('version')!r} (expected {VERSION})", yml)
    return npz, yml, meta


def _dictionary_from(d: dict) -> Dictionary:
    """The :class:`Dictionary` of a model file's ``dictionary`` entry (:meth:`Dictionary.describe`)."""
    return Dictionary(d["kind"], tuple(d["classes"]), tuple(d["attributes"]), float(d["threshold"]), d["mode"])


# ---------------------------------------------------------------------------------------------- classifier


@dataclass
class PlaceClassifier:
    """A dictionary, a naive Bayes model and the place names: bags in, place names out.

    >>> d = make_dictionary("objects", classes=("chair", "sofa"))
    >>> bags = [PlaceBag(c, np.zeros((len(c), 0)), ()) for c in [("chair", "chair"), ("sofa",), ("chair",)]]
    >>> clf = PlaceClassifier(d).fit(bags, ["office", "lounge", "office"])
    >>> clf.predict([PlaceBag(("sofa", "sofa"), np.zeros((2, 0)), ())])
    ['lounge']
    """

    dictionary: Dictionary
    nb: NaiveBayes = field(default_factory=NaiveBayes)
    places: tuple[str, ...] = ()

    def fit(self, bags: Sequence[PlaceBag], labels: Sequence[str],
            places: Optional[Sequence[str]] = None) -> "PlaceClassifier":
        """Fit on bags and their place names; ``places`` fixes the place list (default: sorted labels)."""
        labels = [str(v) for v in labels]
        if len(labels) != len(bags):
            raise InputError(f"labels: expected one label per bag ({len(bags)}), got {len(labels)}")
        self.places = tuple(sorted(set(labels)) if places is None else places)
        unknown = sorted(set(labels) - set(self.places))
        if unknown:
            raise InputError(f"labels: place(s) {unknown} are not in places {list(self.places)}")
        y = np.array([self.places.index(v) for v in labels], dtype=np.int64)
        self.nb.fit(self.dictionary.matrix(bags), y, len(self.places))
        return self

    def predict_index(self, bags: Sequence[PlaceBag]) -> np.ndarray:
        """``(M,)`` indices into :attr:`places`."""
        return self.nb.predict(self.dictionary.matrix(bags))

    def predict(self, bags: Sequence[PlaceBag]) -> list[str]:
        return [self.places[i] for i in self.predict_index(bags)]

    def save(self, path: PathLike) -> tuple[Path, Path]:
        """Write ``path.npz`` (arrays) and ``path.yaml`` (settings); ``path`` without suffix."""
        self.nb._need_fit()
        meta = {"format": FORMAT, "version": VERSION, "places": list(self.places),
                "dictionary": self.dictionary.describe(), "words": len(self.dictionary),
                "naive_bayes": {"model": self.nb.model, "alpha": float(self.nb.alpha),
                                "fit_prior": bool(self.nb.fit_prior)}}
        return _write_model(path, meta, class_count=self.nb.class_count, feature_count=self.nb.feature_count,
                            class_log_prior=self.nb.class_log_prior, feature_log_prob=self.nb.feature_log_prob)

    @classmethod
    def load(cls, path: PathLike) -> "PlaceClassifier":
        """Read a classifier written by :meth:`save` (no pickles, safe YAML)."""
        npz, yml, meta = _read_model_meta(path, FORMAT, "place classifier")
        try:
            d, nbm = meta["dictionary"], meta["naive_bayes"]
            dictionary = _dictionary_from(d)
            nb = NaiveBayes(nbm["model"], float(nbm["alpha"]), bool(nbm["fit_prior"]))
            places = tuple(str(p) for p in meta["places"])
        except (KeyError, TypeError) as exc:
            raise ModelFileError(f"missing or bad key {exc}", yml) from None
        except InputError as exc:
            raise ModelFileError(str(exc), yml) from None
        try:
            with np.load(npz, allow_pickle=False) as z:
                cc, fc = np.asarray(z["class_count"], np.float64), np.asarray(z["feature_count"], np.float64)
        except (OSError, KeyError, ValueError) as exc:
            raise ModelFileError(f"not a readable classifier npz ({exc})", npz) from None
        if cc.shape != (len(places),) or fc.shape != (len(places), len(dictionary)):
            raise ModelFileError(f"arrays have shapes {cc.shape}, {fc.shape}; expected ({len(places)},), "
                                 f"({len(places)}, {len(dictionary)})", npz)
        nb.class_count, nb.feature_count = cc, fc
        return cls(dictionary, nb, places)


# ---------------------------------------------------------------------------------------------- scores


def confusion_matrix(y_true: Sequence[int], y_pred: Sequence[int], n: int) -> np.ndarray:
    """``(n, n)`` int64 counts: row = true place, column = predicted place."""
    t, p = np.asarray(y_true, dtype=np.int64), np.asarray(y_pred, dtype=np.int64)
    if t.shape != p.shape or t.ndim != 1:
        raise InputError(f"y_true, y_pred: expected two (M,) label arrays, got {t.shape} and {p.shape}")
    if t.size and (min(t.min(), p.min()) < 0 or max(t.max(), p.max()) >= n):
        raise InputError(f"y_true, y_pred: labels must lie in [0, {n})")
    cm = np.zeros((n, n), dtype=np.int64)
    np.add.at(cm, (t, p), 1)
    return cm


@dataclass
class PlaceScores:
    """Table A.2 metrics of one labelling.

    ``precision[c] = TP / predicted c`` (0 when c is never predicted, as scikit-learn's
    ``zero_division=0``), ``recall[c] = TP / true c``; the averages are over all places
    (macro); ``accuracy`` is the fraction of bags labelled correctly.
    """

    precision: np.ndarray
    recall: np.ndarray
    accuracy: float
    confusion: Optional[np.ndarray] = None

    @property
    def avg_precision(self) -> float:
        return float(np.mean(self.precision))

    @property
    def avg_recall(self) -> float:
        return float(np.mean(self.recall))

    def row(self) -> list[float]:
        """``[avg_precision, avg_recall, overall_accuracy]`` (the columns of Table A.2)."""
        return [self.avg_precision, self.avg_recall, float(self.accuracy)]


def score_predictions(y_true: Sequence[int], y_pred: Sequence[int], n: int) -> PlaceScores:
    """Per-place precision and recall and the overall accuracy of predictions over ``n`` places."""
    cm = confusion_matrix(y_true, y_pred, n)
    tp = np.diag(cm).astype(np.float64)
    pred, true = cm.sum(axis=0), cm.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        precision = np.where(pred > 0, tp / np.maximum(pred, 1), 0.0)
        recall = np.where(true > 0, tp / np.maximum(true, 1), 0.0)
    acc = float(tp.sum() / cm.sum()) if cm.sum() else 0.0
    return PlaceScores(precision, recall, acc, cm)


def _freq(counts: Sequence[float], name: str) -> np.ndarray:
    c = np.asarray(counts, dtype=np.float64)
    if c.ndim != 1 or c.size == 0 or c.min() < 0 or c.sum() <= 0:
        raise InputError(f"{name}: expected non-negative per-place counts with a positive sum")
    return c / c.sum()


def random_baseline(test_counts: Sequence[float]) -> PlaceScores:
    """Expected scores of uniform random labelling (in the limit of many test bags).

    Every place is predicted with probability ``1/P``: ``precision[c] = q_c`` (the test frequency),
    ``recall[c] = 1/P``, accuracy ``1/P``; the average precision is ``1/P`` (appendix A: 1/9).
    """
    q = _freq(test_counts, "test_counts")
    n = len(q)
    return PlaceScores(q.copy(), np.where(q > 0, 1.0 / n, 0.0), 1.0 / n)


def class_biased_baseline(train_counts: Sequence[float], test_counts: Sequence[float],
                          rule: Literal["majority", "proportional"] = "majority") -> PlaceScores:
    """Expected scores of labelling by the training prior alone.

    ``majority`` (the appendix): always the most frequent training place ``m`` - accuracy ``q_m``,
    precision ``q_m`` for ``m`` and 0 elsewhere, recall 1 for ``m`` and 0 elsewhere.
    ``proportional``: place ``c`` drawn with its training frequency ``p_c`` - precision ``q_c``
    where ``p_c > 0``, recall ``p_c``, accuracy ``sum_c p_c q_c``.
    """
    p, q = _freq(train_counts, "train_counts"), _freq(test_counts, "test_counts")
    if p.shape != q.shape:
        raise InputError(f"train_counts, test_counts: expected the same places, got {p.shape} and {q.shape}")
    if rule == "majority":
        m = int(np.argmax(p))
        prec, rec = np.zeros_like(q), np.zeros_like(q)
        prec[m] = q[m]
        rec[m] = 1.0 if q[m] > 0 else 0.0
        return PlaceScores(prec, rec, float(q[m]))
    if rule == "proportional":
        return PlaceScores(np.where(p > 0, q, 0.0), np.where(q > 0, p, 0.0), float(p @ q))
    raise InputError(f"rule: must be 'majority' or 'proportional', got {rule!r}")


# ---------------------------------------------------------------------------------------------- pipeline


@dataclass
class RoomObservations:
    """What the pipeline saw in one room: one bag per frame (single images) and the map's objects.

    Attributes:
        place: the room type (label).
        images: one :class:`PlaceBag` per frame (its detections and their attribute
            probabilities; a frame without detections is an empty bag).
        map_classes, map_probs, map_observations, map_modeled: every object of the map - class,
            OAD ``(N, K)`` (NaN for a stairway), observations, whether it was modeled (fitted at
            least once, i.e. exported to map.json by default).
        attributes: ``K`` attribute names.
    """

    place: str
    images: list[PlaceBag]
    map_classes: tuple[str, ...]
    map_probs: np.ndarray
    map_observations: np.ndarray
    map_modeled: np.ndarray
    attributes: tuple[str, ...]

    def map_bag(self, min_observations: int = 0, modeled_only: bool = True) -> PlaceBag:
        """The map as one bag: its modeled objects (or all) with at least ``min_observations``."""
        keep = np.asarray(self.map_observations) >= min_observations
        if modeled_only:
            keep &= np.asarray(self.map_modeled, bool)
        idx = np.flatnonzero(keep)
        return PlaceBag(tuple(self.map_classes[i] for i in idx), self.map_probs[idx], self.attributes)

    def save(self, path: PathLike) -> Path:
        """Write one npz (no pickles; strings as unicode arrays)."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        lengths = np.array([len(b) for b in self.images], np.int64)
        cls = [c for b in self.images for c in b.classes]
        probs = np.concatenate([b.probs for b in self.images]) if self.images else np.zeros((0, len(self.attributes)))
        tmp = p.with_name(p.name + ".tmp.npz")
        np.savez(tmp, place=np.array(self.place), attributes=np.array(self.attributes, dtype=str),
                 image_lengths=lengths, image_classes=np.array(cls, dtype=str).reshape(-1), image_probs=probs,
                 map_classes=np.array(self.map_classes, dtype=str).reshape(-1), map_probs=self.map_probs,
                 map_observations=np.asarray(self.map_observations, np.int64),
                 map_modeled=np.asarray(self.map_modeled, bool))
        os.replace(tmp, p)
        return p

    @classmethod
    def load(cls, path: PathLike) -> "RoomObservations":
        try:
            with np.load(path, allow_pickle=False) as z:
                attrs = tuple(str(a) for a in z["attributes"])
                lengths = z["image_lengths"]
                icls = [str(c) for c in z["image_classes"]]
                iprobs = np.asarray(z["image_probs"], np.float64)
                offs = np.concatenate([[0], np.cumsum(lengths)])
                images = [PlaceBag(tuple(icls[a:b]), iprobs[a:b], attrs) for a, b in zip(offs[:-1], offs[1:])]
                return cls(str(z["place"]), images, tuple(str(c) for c in z["map_classes"]),
                           np.asarray(z["map_probs"], np.float64).reshape(-1, len(attrs)),
                           np.asarray(z["map_observations"]), np.asarray(z["map_modeled"], bool), attrs)
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"not a readable room-observations npz ({exc})", path) from None


def observe_room(sim, cfg: "Config", segmentation: str = "box", stairs: bool = True, progress: bool = False,
                 scorer: Optional[Callable] = None) -> RoomObservations:
    """Run the mapping pipeline over a simulated room; keep every frame's detections and the map.

    Each frame's detections are scored once by the attribute model; the same probabilities
    form the frame's single-image bag and feed :func:`~aom_torch.mapping.pipeline.build_map`.
    With ``stairs``, the chapter-3 detector runs on every frame; a frame whose depth gives a
    stairway observation gets a ``stairway`` word too (a robot finds stairs in one frame).

    Args:
        sim: a :class:`~aom_torch.sim.Simulator` (frames are rendered here, in order).
        cfg: configuration (``general.threads``, ``general.classes``, mapping settings).
        segmentation: a segmenter of :data:`~aom_torch.mapping.pipeline.SEGMENTERS`.
        stairs: detect stairways from depth.
        progress: show a progress bar.
        scorer: attribute scorer (default :func:`~aom_torch.mapping.pipeline.load_scorer`).
    """
    from aom_torch.mapping.mapper import Mapper
    from aom_torch.mapping.pipeline import build_map, load_scorer, make_segmenter

    attrs = tuple(cfg.general.attributes)
    base = scorer if scorer is not None else load_scorer(cfg, required=True)
    seen: dict[int, tuple[list[str], np.ndarray]] = {}
    stair_frames: set[int] = set()

    def recording_scorer(frame, dets, masks=None):
        p = base(frame, dets, masks)
        seen[frame.index] = ([d.class_name for d in dets], np.asarray(p, np.float64))
        return p

    mapper = Mapper(cfg)
    hook = None
    if stairs and "stairway" in cfg.general.classes:
        from aom_torch.stairs.mapping import StairwayHook

        hook = StairwayHook(mapper)

    def frames():
        for i in range(len(sim)):
            f = sim.frame(i).to_frame(sim.K)
            if hook is not None and hook(f) is not None:
                stair_frames.add(f.index)
            yield f

    mapper, _ = build_map(frames(), lambda f: f.detections, make_segmenter(segmentation, cfg), cfg, mapper=mapper,
                          scorer=recording_scorer, progress=progress, total=len(sim))
    images = []
    for i in range(len(sim)):
        c, p = seen.get(i, ([], np.zeros((0, len(attrs)))))
        if i in stair_frames:
            c, p = c + ["stairway"], np.concatenate([p, np.full((1, len(attrs)), np.nan)])
        images.append(PlaceBag(tuple(c), p, attrs))
    classes, rows, obs, modeled = [], [], [], []
    for o in mapper.amap.objects:
        classes.append(o.class_name)
        oad = o.model.oad
        rows.append(oad.values[[oad.names.index(a) for a in attrs]] if oad is not None and oad.count
                    else np.full(len(attrs), np.nan))
        obs.append(o.number_of_observations)
        modeled.append(bool(o.modeled))
    return RoomObservations(sim.spec.room_type, images, tuple(classes),
                            np.array(rows, np.float64).reshape(len(classes), len(attrs)),
                            np.array(obs, np.int64), np.array(modeled, bool), attrs)
