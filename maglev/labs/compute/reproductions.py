"""The sources' figures and tables a worksheet step shows beside the student's run (``reproduce = "..."``),
each computed by the engine and the design functions on the step's configuration.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from maglev.analysis import spectrum
from maglev.config import Config, with_overrides
from maglev.elias import PRINTED_GAINS
from maglev.engine import signal_units
from maglev.jsonable import jsonable
from maglev.labs.compute.computations import _open_loop_twin
from maglev.labs.compute.sources import AnswerError, cached_design, cached_simulate, paper_entries


# ------------------------------------------------------------------------------------------
# reproductions of the sources' figures and tables
# ------------------------------------------------------------------------------------------
REPRODUCTIONS: dict[str, Callable[[Config], dict]] = {}
REPRODUCTION_TITLES: dict[str, dict] = {}


def reproduction(name: str, pt: str, en: str):
    def deco(fn):
        REPRODUCTIONS[name] = fn
        REPRODUCTION_TITLES[name] = {"pt": pt, "en": en}
        return fn
    return deco


def _thin(t: np.ndarray, n: int = 1500) -> slice:
    step = max(1, int(math.ceil(len(t) / n)))
    return slice(None, None, step)


def _series(res, names: list[str], scale: dict | None = None) -> dict:
    t = res.signals["t"]
    sl = _thin(t)
    scale = scale or {}
    units = signal_units(res.config)
    return {"x": {"name": "t", "unit": "s", "values": t[sl].tolist()},
            "series": [{"name": n, "unit": scale.get(n, (1.0, units.get(n, "")))[1],
                        "values": (res.signals[n][sl] * scale.get(n, (1.0, ""))[0]).tolist()} for n in names]}


def _with(cfg: Config, **ov) -> Config:
    return with_overrides(cfg, {k.replace("__", "."): v for k, v in ov.items()})


@reproduction("pabst-figure-11", "Figura 11: malha aberta", "Figure 11: open loop")
def _fig11(cfg):
    res = cached_simulate(cfg)
    out = _series(res, ["x", "i"])
    out.update(kind="series", note={"pt": "x(t) e i(t) com a tensão de equilíbrio de x_e mantida na bobina",
                                    "en": "x(t) and i(t) with the equilibrium voltage of x_e held on the coil"})
    return out


from maglev.design.pabst_paper import KIND_PT, TABLE_2, TABLE_3, table_3_config, thesis_start  # noqa: E402  (the printed tables' one home)


@reproduction("pabst-table-2", "Tabela 2: potência de e_i(t)", "Table 2: power of e_i(t)")
def _tab2(cfg):
    rows = []
    base = _with(cfg, outer__kind="none") if cfg.outer.kind != "none" else cfg
    # the thesis's start, its x excepted: the current loop alone drives x (Figure 16), so x(0) stays the
    # config's; with no prefilter and no x filter here, "zero" changes only i_f(0), which is i(0) = 0 anyway
    base = _with(base, **{k.replace(".", "__"): v for k, v in thesis_start(base, position=False).items()})
    for (disc, f0), printed in TABLE_2.items():
        c = _with(base, inner__discretization=disc, sampling__f0=f0)
        lit = {1: {"inner.literal_eq41": True}, 2: None, 3: {"inner.literal_eq53": True}}[disc]
        ours = cached_simulate(c).metrics["P_ei"]
        ours_lit = cached_simulate(_with(c, **{k.replace(".", "__"): v for k, v in lit.items()})).metrics["P_ei"] if lit else None
        rows.append([disc, f0 / 1000, printed, ours, ours_lit, bool(cached_design(c).figures["inner_discrete_stable"])])
    return {"kind": "table",
            "columns": [{"pt": "Discretização", "en": "Discretization"}, {"pt": "f0 (kHz)", "en": "f0 (kHz)"},
                        {"pt": "Tese: P_ei (A²)", "en": "Thesis: P_ei (A²)"}, {"pt": "Nosso: P_ei (A²)", "en": "Ours: P_ei (A²)"},
                        {"pt": "Nosso, eq. 41/53 como impressas", "en": "Ours, eq. 41/53 as printed"},
                        {"pt": "malha amostrada estável", "en": "sampled loop stable"}],
            "rows": rows}


@reproduction("pabst-figure-21", "Figuras 17 e 21: espectro da corrente em malha aberta e fechada",
              "Figures 17 and 21: spectrum of the current in open and closed loop")
def _fig21(cfg):
    t0 = 0.03
    closed = cached_simulate(cfg, 0.5)
    opened = cached_simulate(_open_loop_twin(cfg, closed, t0), 0.5)
    sp_c = spectrum(closed.signals["t"], closed.signals["i"], t0)
    sp_o = spectrum(opened.signals["t"], opened.signals["i"], t0)
    sel = (sp_c["f"] > 0) & (sp_c["f"] <= 5000.0)
    sl = _thin(sp_c["f"][sel])
    return {"kind": "series", "x": {"name": "f", "unit": "Hz", "values": sp_c["f"][sel][sl].tolist()},
            "series": [{"name": "i, malha aberta / open loop (dB)", "unit": "dB A", "values": sp_o["amplitude_db"][sel][sl].tolist()},
                       {"name": "i, malha fechada / closed loop (dB)", "unit": "dB A", "values": sp_c["amplitude_db"][sel][sl].tolist()}],
            "note": {"pt": "A mesma posição aleatória (Figura 16); em malha aberta a bobina fica na tensão de equilíbrio"
                           " da corrente média da malha fechada. Espectro de 30 a 500 ms, média removida.",
                     "en": "The same random position (Figure 16); in open loop the coil is held at the equilibrium"
                           " voltage of the closed loop's mean current. Spectrum from 30 to 500 ms, mean removed."}}


@reproduction("pabst-table-3", "Tabela 3: potências dos sinais de erro e de perturbação",
              "Table 3: powers of the error and disturbance signals")
def _tab3(cfg):
    rows = []
    for (kind, f0), printed in TABLE_3.items():
        # started as the thesis starts (filters at 0, x(0) = D/2): see pabst_paper.thesis_start
        m = cached_simulate(table_3_config(cfg, kind, f0), 1.0).metrics
        rows.append([{"pt": KIND_PT[kind], "en": kind}, f0 / 1000, *printed, m["P_ex"], m["P_ei"], m["P_fd"], m["P_ea"]])
    cols = ["P_ex (m²)", "P_ei (A²)", "P_fd (N²)", "P_ea (V²)"]
    return {"kind": "table",
            "columns": [{"pt": "Referência", "en": "Reference"}, {"pt": "f0 (kHz)", "en": "f0 (kHz)"}]
            + [{"pt": f"Tese: {c}", "en": f"Thesis: {c}"} for c in cols]
            + [{"pt": f"Nosso, início da tese: {c}", "en": f"Ours, thesis's start: {c}"} for c in cols],
            "note": {"pt": "Como na tese (seção 3), os filtros e controladores partem de zero e a esfera de x(0) = D/2,"
                           " encostada na bobina.",
                     "en": "As in the thesis (section 3), the filters and controllers start at zero and the sphere at"
                           " x(0) = D/2, resting on the coil."},
            "rows": rows}


@reproduction("pabst-figure-27", "Figura 27: controle PD discretizado", "Figure 27: discretized PD control")
def _fig27(cfg):
    out = _series(cached_simulate(cfg), ["x_ref", "x"])
    out["kind"] = "series"
    return out


@reproduction("pabst-figure-33", "Figuras 33-34: faixas de operação a 1 kHz",
              "Figures 33-34: operating ranges at 1 kHz")
def _fig33(cfg):
    runs = []
    t_ref = None
    for ref in (0.006, 0.02, 0.03, 0.04, 0.05, 0.06):
        res = cached_simulate(_with(cfg, sampling__f0=1000.0, reference__kind="constant", reference__mean=ref,
                                    initial__x=ref), 1.0)
        t = res.signals["t"]
        sl = _thin(t)
        t_ref = t[sl]
        runs.append({"name": f"x (x_ref = {ref * 1e3:g} mm)", "unit": "m", "values": res.signals["x"][sl].tolist()})
    return {"kind": "series", "x": {"name": "t", "unit": "s", "values": t_ref.tolist()}, "series": runs}


@reproduction("pabst-figure-35", "Figuras 35-36: perfis de referência a 2 kHz",
              "Figures 35-36: reference profiles at 2 kHz")
def _fig35(cfg):
    series = []
    t_ref = None
    for kind in ("square", "triangle", "sine"):
        res = cached_simulate(_with(cfg, reference__kind=kind), 1.0)
        t = res.signals["t"]
        sl = _thin(t)
        t_ref = t[sl]
        series.append({"name": f"x ({kind})", "unit": "m", "values": res.signals["x"][sl].tolist()})
        series.append({"name": f"i ({kind})", "unit": "A", "values": res.signals["i"][sl].tolist()})
    return {"kind": "series", "x": {"name": "t", "unit": "s", "values": t_ref.tolist()}, "series": series}


def _paper_rows(entries) -> dict:
    return {"kind": "table",
            "columns": [{"pt": "Grandeza", "en": "Quantity"}, {"pt": "Onde", "en": "Where"},
                        {"pt": "Impresso", "en": "Printed"}, {"pt": "Calculado", "en": "Computed"},
                        {"pt": "Unidade", "en": "Unit"}, {"pt": "Confere", "en": "Agrees"}, {"pt": "Nota", "en": "Note"}],
            "rows": [[_en_pt(e, "quantity"), _en_pt(e, "where"), e.paper, e.computed, e.unit, e.agrees, _en_pt(e, "note")]
                     for e in entries]}


def _en_pt(entry, name: str) -> dict:
    return {"pt": entry.text(name, "pt"), "en": entry.text(name, "en")}


@reproduction("paper-check", "Conferência dos números impressos", "Paper check of the printed numbers")
def _pc(cfg):
    return _paper_rows(paper_entries(cfg))


@reproduction("specht-figure-2", "Figura 2: resposta ao degrau de referência", "Figure 2: response to the reference step")
def _sp2(cfg):
    out = _series(cached_simulate(cfg), ["x_ref", "x", "v"])
    out["kind"] = "series"
    return out


@reproduction("specht-figure-4", "Figura 4: erros de estimação do observador", "Figure 4: observer estimation errors")
def _sp4(cfg):
    out = _series(cached_simulate(cfg), ["x", "e_x", "e_i", "e_c"])
    out["kind"] = "series"
    return out


@reproduction("elias-figure-3", "Figuras 2-3: estado e sinal de controle", "Figures 2-3: state and control signal")
def _el3(cfg):
    out = _series(cached_simulate(cfg), ["x1", "c", "u", "w"])
    out["kind"] = "series"
    return out


@reproduction("elias-table-1", "Tabela 1: ganhos dos Teoremas 2.1 e 2.2", "Table 1: gains of Theorems 2.1 and 2.2")
def _el_t1(cfg):
    rep = cached_design(cfg).to_json()["gains"]
    rows = []
    for th in ("2.1", "2.2"):
        ours = rep.get(f"theorem_{th}", {}).get("K") or []
        for j, printed in enumerate(np.asarray(PRINTED_GAINS[th]).reshape(-1, 2).tolist()):
            o = ours[j] if j < len(ours) else [None, None]
            o = np.asarray(o, dtype=float).ravel().tolist() if o is not None else [None, None]
            rows.append([th, f"K{j + 1}", printed[0], printed[1], o[0], o[1]])
    return {"kind": "table",
            "columns": [{"pt": "Teorema", "en": "Theorem"}, {"pt": "Regra", "en": "Rule"},
                        {"pt": "Impresso k1", "en": "Printed k1"}, {"pt": "Impresso k2", "en": "Printed k2"},
                        {"pt": "Nosso k1", "en": "Ours k1"}, {"pt": "Nosso k2", "en": "Ours k2"}],
            "rows": rows}


def reproduce(name: str, cfg: Config) -> dict:
    fn = REPRODUCTIONS.get(name)
    if fn is None:
        raise AnswerError(f"reproduce: unknown figure or table '{name}'; registered: {', '.join(sorted(REPRODUCTIONS))}")
    data = fn(cfg)
    data = jsonable(data)
    data["id"] = name
    data["title"] = REPRODUCTION_TITLES[name]
    return data


__all__ = ["COMPUTATIONS", "REPRODUCTIONS", "AnswerError", "cached_design", "cached_simulate", "clear_caches",
           "config_with", "evaluate", "reproduce", "ConfigError"]
