"""A live session's record (app.live.history.History): windows of its ring buffer, wrapped or not."""

from __future__ import annotations

import numpy as np
import pytest

from app.live.history import History


def _expected(h: History, seconds, max_points, rate, names):
    """The same window from the record unrolled oldest-first (h.rows()), by the documented rule."""
    allrows = h.rows()
    m = len(allrows) if not (seconds and rate) else min(len(allrows), int(np.ceil(seconds * rate)) + 1)
    stride = int(np.ceil(m / max_points)) if max_points and m > max_points else 1
    picked = allrows[len(allrows) - 1 - np.arange(0, m, stride)][::-1]  # from the newest, every stride-th
    if seconds is not None and len(picked):
        picked = picked[picked[:, 0] >= picked[-1, 0] - seconds * (1 + 1e-9)]
    return picked if names is None else picked[:, [h.col[n] for n in names]]


@pytest.mark.parametrize("names", [None, ("t", "b"), ("b", "t"), ("a",)])
@pytest.mark.parametrize("seconds,max_points", [(None, None), (2.0, None), (3.3, 40), (50.0, None), (0.05, None)])
def test_block_is_the_window_of_the_unrolled_record(names, seconds, max_points):
    rng = np.random.default_rng(7)
    h = History(("t", "a", "b"), 1000)
    t_next = 0.0
    for _ in range(60):  # chunks of random length: the ring wraps at every place
        k = int(rng.integers(1, 400))
        t = t_next + np.arange(k) / 100.0
        t_next = t[-1] + 0.01
        h.append({"t": t, "a": rng.normal(size=k), "b": rng.normal(size=k)})
        got = h.block(seconds, max_points, rate=100.0 if seconds else None, names=names)
        np.testing.assert_array_equal(got, _expected(h, seconds, max_points, 100.0 if seconds else None, names))


def test_rows_of_an_array_and_of_a_dict_are_the_same_record():
    a, b = History(("t", "x"), 10), History(("t", "x"), 10)
    rows = np.column_stack([np.arange(7.0), np.arange(7.0) ** 2])
    a.append(rows)
    b.append({"t": rows[:, 0], "x": rows[:, 1]})
    np.testing.assert_array_equal(a.rows(), b.rows())
    b.append({"t": np.array([7.0])})  # a signal the chunk lacks is NaN, never left over
    assert np.isnan(b.latest()["x"]) and b.latest()["t"] == 7.0


def test_between_and_times_are_the_rows_of_the_unrolled_record():
    """The Medições' window (History.between): rows i0..i1 of the record oldest-first, any columns,
    at every place the ring wraps."""
    rng = np.random.default_rng(3)
    h = History(("t", "a", "b"), 500)
    t_next = 0.0
    for _ in range(40):
        k = int(rng.integers(1, 300))
        t = t_next + np.arange(k) / 100.0
        t_next = t[-1] + 0.01
        h.append({"t": t, "a": np.sin(t), "b": rng.normal(size=k)})
        allrows = h.rows()
        assert np.array_equal(h.times(), allrows[:, 0])
        i0 = int(rng.integers(0, h.n))
        i1 = int(rng.integers(i0, h.n + 1))
        for names in (None, ("t", "b")):
            got = h.between(i0, i1, names)
            assert list(got) == [n for n in h.names if names is None or n in names]
            for n, col in got.items():
                assert np.array_equal(col, allrows[i0:i1, h.col[n]]), (n, i0, i1, h.head, h.n)
