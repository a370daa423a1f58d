"""The four sources of an expected answer, resolved on a configuration: a design report's path, a
paper-check entry, a run's metric or statistic; with the caches of designs and runs they share, and
:class:`AnswerError`, what an answer that cannot be computed raises.
"""

from __future__ import annotations

from typing import Any

import maglev
from maglev.config import Config
from maglev.design.pabst_paper import paper_check
from maglev.design.report import printed_value
from maglev.memo import Memo
from maglev.plant import PabstParams


# ------------------------------------------------------------------------------------------
# caches
# ------------------------------------------------------------------------------------------
# a worksheet's reference runs and designs, by configuration: 96 of each (a class's worksheets hold
# about 110 questions, most sharing a few configurations)
_runs: Memo = Memo(96)
_designs: Memo = Memo(96)


def _key(cfg: Config) -> str:
    return cfg.model_dump_json()


def cached_simulate(cfg: Config, duration: float | None = None):
    d = float(duration if duration is not None else cfg.duration)
    return _runs.get((_key(cfg), d), lambda: maglev.simulate(cfg, duration=d))


def cached_design(cfg: Config):
    return _designs.get(_key(cfg), lambda: maglev.design_report(cfg))


def clear_caches() -> None:
    _runs.clear()
    _designs.clear()


class AnswerError(ValueError):
    """An answer specification that cannot be computed (unknown path, metric, computation ...)."""


# ------------------------------------------------------------------------------------------
# resolving the four sources
# ------------------------------------------------------------------------------------------
def resolve_path(data: Any, path: str) -> Any:
    """Follow a dotted path through dicts and lists; a key may itself contain dots (``theorem_2.1``)."""
    parts = [p for p in path.split(".") if p != ""]
    cur = data
    i = 0
    while i < len(parts):
        if isinstance(cur, dict):
            for j in range(len(parts), i, -1):  # longest key first
                k = ".".join(parts[i:j])
                if k in cur:
                    cur = cur[k]
                    i = j
                    break
            else:
                keys = ", ".join(sorted(map(str, cur)))[:300]
                raise AnswerError(f"'{'.'.join(parts[:i + 1])}' not found (known here: {keys})")
        elif isinstance(cur, (list, tuple)) or hasattr(cur, "tolist"):
            seq = cur.tolist() if hasattr(cur, "tolist") else cur
            try:
                cur = seq[int(parts[i])]
            except (ValueError, IndexError):
                raise AnswerError(f"'{'.'.join(parts[:i + 1])}': index {parts[i]!r} not in a list of {len(seq)}") from None
            i += 1
        else:
            raise AnswerError(f"'{'.'.join(parts[:i])}' is a value, not a section")
    return cur


def design_value(cfg: Config, path: str) -> Any:
    rep = cached_design(cfg)
    data = rep.to_json()
    root = path.split(".", 1)[0]
    if root not in ("gains", "figures", "poles", "realizable", "problems"):
        # shorthand: inner.kp = gains.inner.kp, inner_max_abs_z = figures.inner_max_abs_z
        for sect in ("gains", "figures"):
            try:
                return resolve_path(data[sect], path)
            except AnswerError:
                pass
        raise AnswerError(f"design: '{path}' is neither in gains nor in figures of the {cfg.architecture} design"
                          f" (gains: {', '.join(data['gains'])}; figures: {', '.join(data['figures'])})")
    try:
        return resolve_path(data, path)
    except AnswerError as exc:
        raise AnswerError(f"design: {exc}") from None


def paper_entries(cfg: Config) -> list:
    if cfg.architecture == "cascade":

        return paper_check(PabstParams.from_config(cfg.plant))
    return cached_design(cfg).paper_check


def paper_value(cfg: Config, quantity: str, field: str) -> Any:
    entries = paper_entries(cfg)
    for e in entries:
        if e.quantity == quantity:
            if field == "paper":
                return printed_value(e.paper)[0]
            return e.agrees if field == "agrees" else e.computed
    names = "; ".join(e.quantity for e in entries)[:600]
    raise AnswerError(f"paper_check: no entry '{quantity}' (entries: {names})")


from maglev.measurements import STAT_RE as _STAT_RE, STATS as _STATS  # noqa: E402 - one home for a statistic


def simulate_value(cfg: Config, what: str, duration: float | None, window, f_min: float) -> Any:
    return run_value(cached_simulate(cfg, duration), what, window, f_min)


def run_value(res, what: str, window, f_min: float) -> Any:
    """A run metric (``P_ex``) or a statistic of a signal (``std(x)``) over ``window`` of a result."""
    m = _STAT_RE.match(what)
    if not m:
        try:
            val = resolve_path(res.metrics, what.strip())
        except AnswerError as exc:
            raise AnswerError(f"simulate: metric {exc}; or a statistic like std(x)"
                              f" ({', '.join(_STATS)})") from None
        return val
    stat, sig = m.groups()
    if stat not in _STATS:
        raise AnswerError(f"simulate: unknown statistic '{stat}'; allowed: {', '.join(_STATS)}")
    if sig not in res.signals:
        raise AnswerError(f"simulate: unknown signal '{sig}'; signals of this run: {', '.join(res.signals)}")
    t, y = res.signals["t"], res.signals[sig]
    if window:
        t0 = window[0]
        t1 = window[1] if len(window) > 1 else t[-1] + 1.0
        sel = (t >= t0) & (t <= t1)
        t, y = t[sel], y[sel]
    if len(t) < 2:
        raise AnswerError(f"simulate: the window {window} holds no samples of a {res.signals['t'][-1]:.3g} s run")
    return _STATS[stat](t, y, f_min)


