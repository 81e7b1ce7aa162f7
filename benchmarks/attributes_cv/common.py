"""What the study scripts of this folder share: the cache folders, seed ranges and the cached
feature files of a set of sequences."""
from pathlib import Path
from typing import Iterable, Iterator

W4, W6 = Path("/tmp/aom_attr_h4"), Path("/tmp/aom_attr_h6")   # renders + box/mask features; HCS masks + material columns


def seed_range(text: str) -> list[int]:
    """``"100-159"`` -> ``[100, ..., 159]`` (inclusive)."""
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def cached_sequences(scenes: Iterable[str], seeds: Iterable[int], cache: str) -> Iterator[tuple[str, dict]]:
    """``(name, tensors)`` of every ``W4/cache/<scene>_<seed>.safetensors`` that exists and holds boxes
    (numpy arrays: box, mask, labels, known, groups), seeds outer, scenes inner."""
    from safetensors.numpy import load_file

    for d in seeds:
        for sc in scenes:
            p = W4 / cache / f"{sc}_{d}.safetensors"
            if not p.is_file():
                continue
            t = load_file(str(p))
            if len(t["box"]):
                yield f"{sc}_{d}", t
