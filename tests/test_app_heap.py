"""The service's collector tuning (app/heap.py): start-up heap frozen, pauses recorded for /healthz."""

from __future__ import annotations

import gc
import time

from app.heap import GC_THRESHOLDS, freeze_startup_heap, pause_log


def test_startup_heap_is_frozen_and_long_pauses_are_logged():
    old = gc.get_threshold()
    try:
        frozen = freeze_startup_heap()
        assert frozen > 1000 and gc.get_freeze_count() == frozen
        assert gc.get_threshold() == GC_THRESHOLDS
        heap = [[[] for _ in range(50)] for _ in range(6000)]  # 300 000 tracked objects, not frozen
        t0 = time.monotonic()
        gc.collect()  # a full collection walks them: a pause of several ms
        new = [(t, s, g) for t, s, g in pause_log() if t >= t0]
        assert new and new[-1][2] == 2 and new[-1][1] >= 0.005
        del heap
    finally:
        gc.unfreeze()
        gc.set_threshold(*old)
