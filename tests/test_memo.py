"""maglev/memo.py: the one bounded memo (compute's runs and designs, the design process's reports,
the Elias LMI problems and gains)."""

import threading

import pytest

from maglev.memo import Memo


def test_makes_once_keeps_the_recent_and_drops_the_oldest():
    made = []
    m = Memo(2)

    def make(k):
        return lambda: made.append(k) or k * 10
    assert m.get("a", make("a")) == "a" * 10 and m.get("a", make("a")) == "a" * 10 and made == ["a"]
    m.get("b", make("b"))
    m.get("a", make("a"))  # a is now the most recent
    m.get("c", make("c"))  # b, the least recently used, goes
    assert "a" in m and "c" in m and "b" not in m and len(m) == 2
    m.clear()
    assert len(m) == 0
    with pytest.raises(ValueError):
        Memo(0)


def test_threads_share_it():
    m = Memo(1000)
    errors = []

    def work(i):
        try:
            for j in range(200):
                assert m.get((i + j) % 300, lambda j=j, i=i: (i + j) % 300) == (i + j) % 300
        except Exception as exc:  # pragma: no cover - the failure is reported below
            errors.append(exc)
    ts = [threading.Thread(target=work, args=(i,)) for i in range(8)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    assert not errors and len(m) == 207  # keys 0 .. 7 + 199


def test_put_and_peek_keep_a_bounded_table():
    """The answers' store keeps names and attempt counts with put/peek: bounded, the oldest put dropped."""
    m = Memo(2)
    m.put("a", 1)
    m.put("b", 2)
    assert m.peek("a") == 1 and m.peek("zz", 0) == 0
    m.put("a", 5)  # replaced, and now the most recent
    m.put("c", 3)  # drops "b", the least recently put
    assert m.peek("b") is None and m.peek("a") == 5 and m.peek("c") == 3 and len(m) == 2
    assert m.get("a", lambda: 99) == 5  # get sees what put kept
