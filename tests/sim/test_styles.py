"""Room styles (aom_torch.sim.styles): a styled room's materials follow its weights; no style changes nothing."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from aom_torch.core.errors import InputError
from aom_torch.sim import builder as builder_mod
from aom_torch.sim import materials as mat_mod
from aom_torch.sim.building import make_building, room_scene
from aom_torch.sim.materials import PALETTES, PRESETS, make_material
from aom_torch.sim.rooms import ROOM_TYPES
from aom_torch.sim.sequence import build_world
from aom_torch.sim.styles import (FAMILIES, PRESET_PALETTE, STYLES, SUBGROUPS, RoomStyle, active_style,
                                  family_of, get_style)


def _reference_make_material(rng, preset, colour=None, **overrides):
    """make_material as it was before styles existed (the reference an unstyled world must match)."""
    extra = {k: overrides.pop(k) for k in ("size",) if k in overrides}
    m = PRESETS[preset](rng, colour, **extra)
    for k, v in overrides.items():
        setattr(m, k, v)
    return m


def _world_signature(w):
    mats = [(m.name, m.kind.value, m.specular, m.shininess, m.transmission, m.texture.levels[0].tobytes())
            for m in w.materials.materials]
    return (w.vertices.tobytes(), w.triangles.tobytes(), w.tri_uv.tobytes(), w.part_material.tobytes(),
            [(o.category, o.is_target, o.area, sorted(o.attributes.items())) for o in w.objects], mats)


def test_every_room_type_has_a_style_over_known_presets_and_colours():
    assert set(STYLES) == set(ROOM_TYPES)
    for fam, members in FAMILIES.items():
        assert all(p in PRESETS and p in SUBGROUPS for p in members)
        assert all(family_of(p) == fam for p in members)
    for p, pal in PRESET_PALETTE.items():
        assert p in PRESETS and pal in PALETTES
    for s in STYLES.values():
        assert set(s.presets) == set(FAMILIES)
        for p, w in s.colours.items():
            assert set(w) <= set(PALETTES[PRESET_PALETTE[p]])


def test_kitchen_replacement_probabilities_follow_its_weights_by_hand():
    k = STYLES["kitchen"]
    # rigid weights of the kitchen (module constants), affinity 1 inside the wood sub-group, cross = 0.35 outside
    w = {"metal_chrome": 0.3 * 0.35, "metal_brushed": 0.25 * 0.35, "plastic_glossy": 0.15 * 0.35,
         "plastic": 0.15 * 0.35, "wood_painted": 0.1, "wood": 0.05, "metal_painted": 0.05 * 0.35}
    total = sum(w.values())
    got = k.preset_probabilities("wood")
    assert set(got) == set(w)
    for p in w:
        assert got[p] == pytest.approx(w[p] / total)
    # a preset outside every family is never replaced
    assert k.preset_probabilities("screen_on") == {"screen_on": 1.0}
    assert k.preset_probabilities("paint") == {"paint": 1.0}


def test_styled_kitchen_draws_match_its_weights():
    k = STYLES["kitchen"]
    rng = np.random.default_rng(0)
    n = 6000
    draws = [k.remap(rng, "metal_brushed", None) for _ in range(n)]
    # metal sub-group (chrome, brushed, painted) weighs 1, the rest 0.35
    w = {"metal_chrome": 0.3, "metal_brushed": 0.25, "metal_painted": 0.05, "plastic_glossy": 0.15 * 0.35,
         "plastic": 0.15 * 0.35, "wood_painted": 0.1 * 0.35, "wood": 0.05 * 0.35}
    total = sum(w.values())
    freq = Counter(p for p, _ in draws)
    for p, v in w.items():
        q = v / total
        assert abs(freq[p] / n - q) < 4 * np.sqrt(q * (1 - q) / n) + 1e-3, (p, freq[p] / n, q)
    # colours of brushed metal in a kitchen: steel 3 : aluminium 2
    cols = Counter(c for p, c in draws if p == "metal_brushed")
    m = sum(cols.values())
    assert set(cols) == {"steel", "aluminium"}
    assert abs(cols["steel"] / m - 0.6) < 4 * np.sqrt(0.24 / m)
    # through make_material: the material's name carries the drawn preset and colour
    with active_style("kitchen"):
        names = [make_material(rng, "wood_painted").name for _ in range(12)]
    for name in names:
        preset, colour = name.split("/")
        assert preset in FAMILIES["rigid"]
        if preset in k.colours:
            assert colour in k.colours[preset]


SPEC = room_scene("kitchen", num_frames=4)
SEED = 5


@pytest.fixture(scope="module")
def unstyled_kitchen():
    return _world_signature(build_world(SPEC, SEED))


def test_a_styled_kitchen_world_uses_only_the_styles_materials(unstyled_kitchen):
    with active_style("kitchen"):
        w = build_world(SPEC, SEED)
    k = STYLES["kitchen"]
    seen = Counter()
    for m in w.materials.materials:
        preset, colour = m.name.split("/")
        if preset in FAMILIES["upholstery"] + FAMILIES["rigid"]:
            fam = family_of(preset)
            assert k.presets[fam].get(preset, 0) > 0, m.name
            if preset in k.colours:
                assert colour in k.colours[preset], m.name
            seen[preset] += 1
    assert sum(seen.values()) >= 5
    # the unstyled world of the same seed differs (the hook was active)
    assert unstyled_kitchen != _world_signature(w)


def test_no_style_gives_the_world_of_the_unstyled_simulator(monkeypatch, unstyled_kitchen):
    monkeypatch.setattr(builder_mod, "make_material", _reference_make_material)
    with active_style(None):
        before = _world_signature(build_world(SPEC, SEED))
    assert unstyled_kitchen == before


def test_no_style_leaves_the_generator_draws_unchanged():
    for preset in ("wood", "cloth", "glass_green", "metal_chrome", "plastic", "paint", "ceramic"):
        a, b = np.random.default_rng(7), np.random.default_rng(7)
        ma = make_material(a, preset)
        mb = _reference_make_material(b, preset)
        assert ma.name == mb.name
        assert np.array_equal(ma.texture.levels[0], mb.texture.levels[0])
        assert a.bit_generator.state == b.bit_generator.state
    assert mat_mod.ACTIVE_STYLE.get() is None


def test_active_style_is_restored_after_an_error():
    with pytest.raises(RuntimeError):
        with active_style("office"):
            assert mat_mod.ACTIVE_STYLE.get() is STYLES["office"]
            raise RuntimeError("boom")
    assert mat_mod.ACTIVE_STYLE.get() is None


def test_buildings_are_styled_by_default_and_the_key_says_so():
    a = make_building("t", seed=0, rooms_per_type=1, room_types=("office", "kitchen"))
    b = make_building("t", seed=0, rooms_per_type=1, room_types=("office", "kitchen"), styled=False)
    assert [r.style for r in a] == ["office", "kitchen"] and [r.style for r in b] == [None, None]
    assert [r.seed for r in a] == [r.seed for r in b]
    assert all(ra.key != rb.key for ra, rb in zip(a, b))
    assert a[0].key.endswith("_s-office")


def test_bad_styles_raise_input_error():
    with pytest.raises(InputError, match="attic"):
        get_style("attic")
    with pytest.raises(InputError, match="unknown family"):
        RoomStyle("x", {"shiny": {"wood": 1}})
    with pytest.raises(InputError, match="rigid"):
        RoomStyle("x", {"rigid": {"cloth": 1}})
    with pytest.raises(InputError, match="palette"):
        RoomStyle("x", {}, {"wood": {"neon": 1}})
    with pytest.raises(InputError, match="cross"):
        RoomStyle("x", {}, {}, cross=2.0)
