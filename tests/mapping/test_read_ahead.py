"""``iter_readable`` reads frames ahead in a worker thread: order, bad frames and early exit."""

import threading

import pytest

from aom_torch.core.errors import InputError
from aom_torch.mapping.pipeline import READ_AHEAD, RunStats, iter_readable


class _Seq:
    """A random-access sequence whose frame 2 is unreadable; records the threads that read."""

    def __init__(self, n: int, bad=(2,)) -> None:
        self.n, self.bad, self.threads, self.read = n, set(bad), set(), []

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int):
        self.threads.add(threading.current_thread().name)
        self.read.append(i)
        if i in self.bad:
            raise InputError("image file is unreadable (corrupt, truncated or not an image)", f"rgb/{i}.png")
        return f"frame{i}"


def test_frames_come_in_order_bad_ones_counted_and_read_in_the_reader_thread():
    seq, stats = _Seq(7), RunStats()
    assert list(iter_readable(seq, stats)) == [f"frame{i}" for i in (0, 1, 3, 4, 5, 6)]
    assert stats.bad_frames == 1
    assert sorted(seq.read) == list(range(7))                      # each frame read once
    assert all(name.startswith("aom-reader") for name in seq.threads)


def test_strict_raises_the_bad_frames_error_in_order():
    it = iter_readable(_Seq(7), RunStats(), strict=True)
    assert [next(it), next(it)] == ["frame0", "frame1"]
    with pytest.raises(InputError, match="unreadable"):
        next(it)


def test_an_early_stop_reads_at_most_the_look_ahead():
    seq = _Seq(100, bad=())
    it = iter_readable(seq, RunStats())
    assert next(it) == "frame0"
    it.close()                                                     # the reader is shut down, no hang
    assert len(seq.read) <= 1 + READ_AHEAD + 1
