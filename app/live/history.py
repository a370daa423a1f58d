"""A fixed-size record of a live session's last seconds (rows of signals), for plots, spectra and export."""

from __future__ import annotations

import numpy as np


class History:
    def __init__(self, names: tuple[str, ...], capacity: int):
        self.names = tuple(names)
        self.col = {n: j for j, n in enumerate(self.names)}
        self.capacity = int(capacity)
        # written now, not lazily: np.zeros maps untouched pages, and the first write of each later
        # faults it in inside the frame loop (measured: stepping 30 sessions cost 1.6x more for the
        # first history_seconds of every session). A session's memory is taken when it opens.
        self.buf = np.empty((self.capacity, len(self.names)))
        self.buf.fill(0.0)
        self.n = 0  # rows held (<= capacity)
        self.head = 0  # next row to write
        self.appended = 0  # rows ever appended (also counts on across a clear: tells a view the record changed)

    def clear(self) -> None:
        self.n = 0
        self.head = 0
        self.appended += 1

    def append(self, signals: "dict[str, np.ndarray] | np.ndarray") -> None:
        """Add samples: a dict of signals (a missing one is NaN) or an array, a column per name in order."""
        if isinstance(signals, np.ndarray):
            block = signals  # the engine's chunk rows: written into the ring as they are
            rows = len(block)
        else:
            rows = len(signals.get("t", ()))
            if rows:
                nan = np.full(rows, np.nan)
                block = np.stack([signals.get(n, nan) for n in self.names], axis=1)  # one copy, not one per column
        if rows == 0:
            return
        self.appended += rows
        if rows >= self.capacity:
            self.buf[:] = block[-self.capacity:]
            self.head, self.n = 0, self.capacity
            return
        end = self.head + rows
        if end <= self.capacity:
            self.buf[self.head:end] = block
        else:
            k = self.capacity - self.head
            self.buf[self.head:] = block[:k]
            self.buf[:rows - k] = block[k:]
        self.head = end % self.capacity
        self.n = min(self.capacity, self.n + rows)

    def rows(self) -> np.ndarray:
        """All rows held, oldest first (a copy)."""
        if self.n < self.capacity:
            return self.buf[:self.n].copy()
        return np.concatenate([self.buf[self.head:], self.buf[:self.head]])

    def last(self, seconds: float | None = None, max_points: int | None = None,
             rate: float | None = None) -> dict[str, np.ndarray]:
        """Signals of the last ``seconds`` of simulated time, thinned to at most ``max_points`` rows.

        ``rate`` (rows per simulated second) lets it pick the rows without copying the whole record.
        """
        data = self.block(seconds, max_points, rate)
        return {n: data[:, j] for n, j in self.col.items()}

    def block(self, seconds: float | None = None, max_points: int | None = None, rate: float | None = None,
              names: tuple[str, ...] | None = None) -> np.ndarray:
        """The rows of :meth:`last` as one array, only the columns ``names`` (default: all), in that order.

        The live plots need 7 of the 15 signals, as one array they convert in one go.
        """
        m = self.n
        if seconds is not None and rate:
            m = min(self.n, int(np.ceil(seconds * rate)) + 1)
        stride = 1
        if max_points and m > max_points:
            stride = int(np.ceil(m / max_points))
        cols = None if names is None else [self.col[n] for n in names]
        if stride == 1 and m:  # every row (a spectrum, an export): slices of the ring, no index arrays
            start = (self.head - m) % self.capacity
            parts = [(start, min(start + m, self.capacity))]
            if start + m > self.capacity:
                parts.append((0, start + m - self.capacity))
            out = np.concatenate([self.buf[a:b] if cols is None else self.buf[a:b, cols] for a, b in parts])
            if seconds is not None:
                tcol = self.col["t"]
                if cols is None or tcol in cols:
                    t = out[:, tcol if cols is None else cols.index(tcol)]
                else:
                    t = np.concatenate([self.buf[a:b, tcol] for a, b in parts])
                keep = int(np.searchsorted(t, t[-1] - seconds * (1 + 1e-9)))
                out = out[keep:]
            return out
        # newest row first, every stride-th, then back to oldest first
        idx = (self.head - 1 - np.arange(0, m, stride)) % self.capacity
        rows = idx[::-1]
        if seconds is not None and len(rows):
            t = self.buf[rows, self.col["t"]]
            rows = rows[t >= t[-1] - seconds * (1 + 1e-9)]
        if names is None:
            return self.buf[rows]
        return self.buf[rows][:, cols]

    def times(self) -> np.ndarray:
        """The time column of every row held, oldest first."""
        start = (self.head - self.n) % self.capacity
        tcol = self.col["t"]
        return np.concatenate([self.buf[start:min(start + self.n, self.capacity), tcol],
                               self.buf[:max(0, start + self.n - self.capacity), tcol]])

    def between(self, i0: int, i1: int, names: tuple[str, ...] | None = None) -> dict[str, np.ndarray]:
        """Rows ``i0 <= k < i1`` (counted from the oldest held), the columns ``names`` (default all), each
        its own contiguous array: slices of the ring, never a copy of the whole rows (the Medições
        panel over 10 s, 50k rows: 10 ms with a row index array, see benchmarks/bench_live.py)."""
        start = (self.head - self.n) % self.capacity
        a, b = (start + i0) % self.capacity, (start + i1) % self.capacity
        parts = [(a, b)] if a < b or i1 == i0 else [(a, self.capacity), (0, b)]
        keep = [n for n in self.names if names is None or n in names]
        return {n: np.concatenate([self.buf[lo:hi, self.col[n]] for lo, hi in parts]) for n in keep}

    def latest(self) -> dict[str, float]:
        if self.n == 0:
            return {}
        row = self.buf[(self.head - 1) % self.capacity]
        return {n: float(row[j]) for n, j in self.col.items()}
