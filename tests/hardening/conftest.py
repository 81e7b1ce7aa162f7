"""One small simulated sequence shared by the hardening tests (rendered once per session)."""

import pytest

from aom_torch.sim import generate_sequence

FAULT_FRAMES = 16


@pytest.fixture(scope="session")
def fault_seq(tmp_path_factory):
    return generate_sequence(tmp_path_factory.mktemp("faults") / "s", scene="default", seed=3,
                             num_frames=FAULT_FRAMES, width=160, height=120, progress=False)


def _mutate_bytes(data: bytes, ops) -> bytes:
    """Apply (kind, position, value) edits: 0 flip a byte, 1 truncate, 2 insert a byte, 3 delete a byte."""
    b = bytearray(data)
    for kind, pos, val in ops:
        if not b:
            break
        i = pos % len(b)
        if kind == 0:
            b[i] ^= (val % 255) + 1
        elif kind == 1:
            del b[i:]
        elif kind == 2:
            b.insert(i, val % 256)
        else:
            del b[i]
    return bytes(b)


@pytest.fixture(scope="session")
def mutate_bytes():
    """The byte mutator of the fuzz tests (see :func:`_mutate_bytes`)."""
    return _mutate_bytes
