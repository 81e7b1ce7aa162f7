"""Attribute labels follow from parts, materials and shape; colours from the albedo in HSV."""

import numpy as np
import pytest

from aom_torch.sim.attributes import (ATTRIBUTES, PartRole, ShapeKind, attribute_vector, colour_attributes,
                                      shape_attributes)
from aom_torch.sim.materials import MaterialLibrary, make_material
from aom_torch.sim.objects import VARIANTS, build_object
from aom_torch.sim.world import build_world_arrays
from aom_torch.sim.rooms import Room


def _world_of(objs, lib):
    room = Room("lounge", (10.0, 10.0, 3.0), objects=objs)
    for k, o in enumerate(objs):
        o.T_world_obj = np.eye(4)
        o.T_world_obj[:3, 3] = [1.0 + 2.0 * k, 1.0, 0.0]
    return build_world_arrays(room, lib, np.random.default_rng(0), sample_density=3000)


def test_attribute_order_is_table_1_1_then_appendix_a():
    assert len(ATTRIBUTES) == 30 and ATTRIBUTES[:3] == ("metal", "plastic", "cloth")
    assert ATTRIBUTES[-10:] == ("red", "yellow", "green", "cyan", "blue", "magenta", "black", "gray", "light", "bright")


@pytest.mark.parametrize("cls", ["chair", "sofa", "diningtable", "tvmonitor", "bottle"])
def test_every_variant_has_the_part_attributes_of_its_parts(cls):
    lib = MaterialLibrary()
    objs = [build_object(cls, np.random.default_rng(s), lib, variant=v) for s, v in enumerate(VARIANTS[cls])]
    w = _world_of(objs, lib)
    for info in w.targets:
        roles = {w.parts[p].role for p in info.parts}
        a = info.attributes
        assert set(a) == set(ATTRIBUTES) and set(a.values()) <= {0, 1}
        for role, name in (("leg", "furniture_leg"), ("seat", "furniture_seat"), ("back", "furniture_back"),
                           ("arm", "furniture_arm"), ("screen", "screen")):
            assert a[name] == int(role in roles), (cls, info.obj.meta["variant"], name)
        kinds = {w.materials[w.parts[p].material].kind.value for p in info.parts}
        for m in ("metal", "plastic", "cloth", "glass", "wood", "wool", "leather"):
            if a[m]:
                assert m in kinds
        if any(w.materials[w.parts[p].material].clear for p in info.parts if w.parts[p].area > 0.1 * info.area):
            assert a["clear"] == 1


def test_class_specific_labels():
    lib = MaterialLibrary()
    chair = build_object("chair", np.random.default_rng(0), lib, variant="dining")
    tv = build_object("tvmonitor", np.random.default_rng(0), lib, variant="monitor")
    wine = build_object("bottle", np.random.default_rng(0), lib, variant="wine")
    lying = build_object("bottle", np.random.default_rng(0), lib, variant="water", lying=True)
    sofa = build_object("sofa", np.random.default_rng(2), lib, variant="leather")
    w = _world_of([chair, tv, wine, lying, sofa], lib)
    a = {o.category + str(i): o.attributes for i, o in enumerate(w.targets)}
    assert a["chair0"]["furniture_leg"] and a["chair0"]["furniture_seat"] and a["chair0"]["furniture_back"]
    assert a["chair0"]["wood"]
    assert a["tvmonitor1"]["screen"] and a["tvmonitor1"]["2d_boxy"] and a["tvmonitor1"]["shiny"]
    assert a["bottle2"]["glass"] and a["bottle2"]["clear"] and a["bottle2"]["vertical_cylinder"]
    assert a["bottle2"]["text"]
    assert a["bottle3"]["plastic"] and a["bottle3"]["horizontal_cylinder"] and not a["bottle3"]["vertical_cylinder"]
    assert a["sofa4"]["leather"] and a["sofa4"]["furniture_seat"] and a["sofa4"]["3d_boxy"]


def test_shape_rules():
    assert shape_attributes(ShapeKind.BOX, (1.0, 1.0, 0.02)) == {"2d_boxy"}
    assert shape_attributes(ShapeKind.BOX, (0.5, 0.6, 0.4)) == {"3d_boxy"}
    assert shape_attributes(ShapeKind.LATHE, (1.0, 0.04)) == {"round"}
    assert shape_attributes(ShapeKind.CYLINDER, (0.07, 0.3), "h") == {"horizontal_cylinder"}
    assert shape_attributes(ShapeKind.SPHERE, (0.3,)) == {"round"}


def test_colour_attributes_follow_appendix_a_bins():
    red = colour_attributes(np.array([[0.9, 0.1, 0.1]] * 10))
    assert red["red"] == 1 and red["bright"] == 1 and sum(red.values()) == 2
    grey = colour_attributes(np.array([[0.4, 0.4, 0.4]] * 10))
    assert grey["gray"] == 1 and not any(grey[c] for c in ("red", "yellow", "green", "cyan", "blue", "magenta"))
    black = colour_attributes(np.array([[0.05, 0.05, 0.06]]))
    assert black["black"] == 1
    mix = colour_attributes(np.array([[0.1, 0.2, 0.8]] * 5 + [[0.1, 0.7, 0.2]] * 5))
    assert mix["blue"] and mix["green"] and not mix["red"]
    # a hue needs > 25 % of the samples, a value bin > 30 %
    few = colour_attributes(np.array([[0.9, 0.9, 0.1]] * 2 + [[0.4, 0.4, 0.4]] * 8))
    assert few["yellow"] == 0 and few["gray"] == 1


def test_world_colour_labels_match_the_dominant_albedo():
    lib = MaterialLibrary()
    sofa = build_object("sofa", np.random.default_rng(0), lib, variant="cloth")
    for p in sofa.parts:
        p.material = lib.add(make_material(np.random.default_rng(1), "cloth", "red"))
    w = _world_of([sofa], lib)
    assert w.targets[0].attributes["red"] == 1 and w.targets[0].attributes["blue"] == 0


def test_unknown_attribute_names_are_refused():
    with pytest.raises(ValueError, match="unknown attribute"):
        attribute_vector(["shinyy"])


def test_part_records_carry_their_labels(small_sim):
    w = small_sim.world
    for info in w.targets:
        for p in info.parts:
            part = w.parts[p]
            assert part.object_id == info.id
            if part.role == PartRole.LEG.value:
                assert "furniture_leg" in part.attributes
