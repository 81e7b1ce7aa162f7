"""One small simulated sequence shared by the hardening tests (rendered once per session)."""

import pytest

from aom_torch.sim import generate_sequence

FAULT_FRAMES = 16


@pytest.fixture(scope="session")
def fault_seq(tmp_path_factory):
    return generate_sequence(tmp_path_factory.mktemp("faults") / "s", scene="default", seed=3,
                             num_frames=FAULT_FRAMES, width=160, height=120, progress=False)
