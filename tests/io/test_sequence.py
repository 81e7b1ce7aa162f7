"""open_sequence picks the reader by folder layout."""

from __future__ import annotations

import re

import pytest

from aom_torch.core.errors import InputError
from aom_torch.io.redwood import RedwoodSequence
from aom_torch.io.sequence import RGBDSequence, open_sequence, sequence_layout
from aom_torch.io.tum import TumSequence


def test_tum_layout_opens_a_tum_sequence_with_its_options(make_tum):
    seq = open_sequence(make_tum([0.0, 0.1]), depth_scale=1000.0)
    assert isinstance(seq, TumSequence) and isinstance(seq, RGBDSequence)
    assert seq.depth_scale == 1000.0 and len(seq) == 2


def test_redwood_layout_opens_a_redwood_sequence(real_dir):
    seq = open_sequence(real_dir / "redwood")
    assert isinstance(seq, RedwoodSequence) and isinstance(seq, RGBDSequence) and len(seq) == 5
    assert sequence_layout(real_dir / "redwood") == "redwood"


def test_other_folders_are_a_clear_error(tmp_path):
    (tmp_path / "rgb.txt").write_text("")  # rgb.txt alone is not enough
    with pytest.raises(InputError, match=re.escape(str(tmp_path)) + ": not a sequence folder: expected rgb.txt and depth.txt"):
        open_sequence(tmp_path)
    with pytest.raises(InputError, match="sequence folder is missing or not a folder"):
        open_sequence(tmp_path / "rgb.txt")
