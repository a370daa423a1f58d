"""The lab's controls: one table, from which the live view builds its widgets, a worksheet's locks are
applied and translated, and ``labs check`` validates the keys a worksheet opens.

Each :class:`Control` is one configuration field (a dotted key of :mod:`maglev.config`) as a student
meets it: a label in pt-BR and English, the unit it is shown in (``scale`` converts: shown = value x
scale), a kind (slider, number, choice, toggle, numbers), a range or choices with translated labels,
and the configurations where it acts (``applies``). A control that does nothing in a configuration
(the reference of a regulator) is not in that configuration's list.

>>> from maglev.config import load_config
>>> [c.key for c in controls_for(load_config("pabst-inner"))][:3]
['sampling.f0', 'limits.v_max', 'inner.discretization']

This module is data and small helpers only (no web imports): ``GET /api/presets/{name}/controls``
serves :func:`controls_json`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any, Callable

KINDS = ("slider", "number", "choice", "toggle", "numbers", "law")  #: law: the text of a control law

#: tabs of the lab's left panel, in order
TABS = ("controller", "reference", "disturbance")


@dataclass(frozen=True)
class Choice:
    value: Any
    pt: str
    en: str

    def label(self, lang: str) -> str:
        return self.en if lang == "en" else self.pt


@dataclass(frozen=True)
class Control:
    """One control of the lab, bound to the configuration field ``key``.

    ``min``/``max``/``step`` are in the shown unit (after ``scale``); ``bounds(cfg)`` replaces
    ``min``/``max`` where the range depends on the plant (a position within the travel).
    ``designed`` names where an optional gain's value comes from while it is None (a path of the
    design report, e.g. ``gains.inner.kp``): the field shows the designed value, and typing one makes
    it a manual override. ``rebuild``: the lab's controls change with this one (the outer controller).
    """

    key: str
    pt: str
    en: str
    kind: str
    tab: str
    group: str
    unit: str = ""
    scale: float = 1.0
    min: float | None = None
    max: float | None = None
    step: float | None = None
    choices: tuple[Choice, ...] = ()
    applies: Callable[[Any], bool] = field(default=lambda cfg: True, compare=False, repr=False)
    bounds: Callable[[Any], tuple[float, float]] | None = field(default=None, compare=False, repr=False)
    designed: str | None = None
    rebuild: bool = False
    count: int | None = None  #: numbers: 1 for a single optional number, None for a list of any length
    hint_pt: str = ""
    hint_en: str = ""

    def label(self, lang: str) -> str:
        return self.en if lang == "en" else self.pt

    def hint(self, lang: str) -> str:
        return (self.hint_en if lang == "en" else self.hint_pt) or ""

    def range(self, cfg) -> tuple[float | None, float | None]:
        """(min, max) in the shown unit for this configuration."""
        if self.bounds is not None:
            lo, hi = self.bounds(cfg)
            return lo * self.scale, hi * self.scale
        return self.min, self.max

    def choice_label(self, value: Any, lang: str) -> str:
        for c in self.choices:
            if c.value == value:
                return c.label(lang)
        return str(value)

    def shown(self, value: Any, lang: str = "pt") -> str:
        """The value as a student reads it: a choice's label, Sim/Não, a number in the shown unit."""
        if self.kind == "choice":
            return self.choice_label(value, lang)
        if self.kind == "toggle":
            return ("yes" if value else "no") if lang == "en" else ("sim" if value else "não")
        if self.kind == "law":  # named, not printed: a law is lines of text
            if not (value and value.strip()):
                return "none: the preset's controller" if lang == "en" else "nenhuma: o controlador do preset"
            n = len(value.strip().splitlines())
            return f"your law, {n} lines" if lang == "en" else f"a sua lei, {n} linhas"
        if value is None:
            return "—"
        if isinstance(value, (list, tuple)):
            return ", ".join(format_number(v * self.scale, lang) for v in value)
        if isinstance(value, str) and value.strip().lower() == "reference":  # initial.x = "reference"
            return "the reference's value at t = 0" if lang == "en" else "o valor da referência em t = 0"
        text = format_number(float(value) * self.scale, lang)
        return f"{text} {self.unit}".strip()


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def format_number(v: float, lang: str = "pt", digits: int = 5) -> str:
    """A number as the language writes it: ``0,0123`` in pt-BR, ``0.0123`` in English; no thousands separator."""
    if v is None or not math.isfinite(v):
        return "—"
    s = f"{v:.{digits}g}"
    if "e" in s:
        m, e = s.split("e")
        s = f"{m}×10{str(int(e)).translate(_SUPERSCRIPT)}"
    return s.replace(".", ",") if lang == "pt" else s


_NUM_RE = re.compile(r"^[+-]?(\d+([.,]\d*)?|[.,]\d+)(e[+-]?\d+)?$", re.I)


class NumberError(ValueError):
    """A number that cannot be read: ``pt`` and ``en`` apart (``str()`` is both, "pt / en")."""

    def __init__(self, pt: str, en: str):
        super().__init__(f"{pt} / {en}")
        self.pt, self.en = pt, en


def parse_number(text: Any) -> float:
    """A number as a student types it: ``0.0123``, ``0,0123``, ``1,23e-2``, ``1.23 x 10^-2``, ``1.23·10⁻²``.

    Raises :class:`NumberError` (a ValueError) for anything else (the message in both languages).
    """
    if isinstance(text, bool):
        raise NumberError("não é um número", "not a number")
    if isinstance(text, (int, float)):
        v = float(text)
    else:
        s = str(text).strip().replace(" ", "").replace("\u2212", "-").replace("×", "x").replace("·", "x").replace("*", "x")
        sup = str.maketrans("⁰¹²³⁴⁵⁶⁷⁸⁹⁻", "0123456789-")
        m = re.match(r"^(.*?)x10\^?\{?([^}]*)\}?$", s)
        if m:
            s = f"{m.group(1)}e{m.group(2).translate(sup)}"
        if s.count(",") == 1 and "." not in s:
            s = s.replace(",", ".")
        elif "," in s:
            raise NumberError(f"'{text}': use vírgula ou ponto decimal, sem separador de milhar",
                              f"'{text}': use one decimal comma or point, no thousands separator")
        if not _NUM_RE.match(s):
            raise NumberError(f"'{text}': não é um número", f"'{text}': not a number")
        v = float(s)
    if not math.isfinite(v):
        raise NumberError("o número deve ser finito", "the number must be finite")
    return v


def parse_numbers(text: str, count: int | None = None) -> list[float]:
    """Numbers as a student types a list: ``-12; -15; -20``, ``-12 -15 -20`` or ``-12, -15, -20``.

    A comma followed by a space separates items; a comma between digits is a decimal comma when
    the items are separated otherwise (``-0,5; 1,25``) or when one number is asked for
    (``count = 1``: ``0,5`` is one half). Raises ValueError (pt-BR and English) on anything else.
    """

    s = re.sub(r",\s+", ";", str(text).strip())
    if not s:
        return []
    if ";" in s:
        parts = s.split(";")
    elif any(ch.isspace() for ch in s):
        parts = s.split()
    elif count == 1:
        parts = [s]
    else:
        parts = s.split(",")
    return [parse_number(p) for p in (p.strip() for p in parts) if p]


# --------------------------------------------------------------------------------------------
# where a control acts
# --------------------------------------------------------------------------------------------
def _cascade(cfg) -> bool:
    return cfg.architecture == "cascade"


def _closed_inner(cfg) -> bool:
    """The cascade with its current PID running (not the open-loop voltage of Figure 11)."""
    return _cascade(cfg) and cfg.inner.open_loop_x_e is None


def _open_loop(cfg) -> bool:
    return _cascade(cfg) and cfg.inner.open_loop_x_e is not None


def _outer(cfg) -> bool:
    return _closed_inner(cfg) and not cfg.current_loop_only


def _current_only(cfg) -> bool:
    return _closed_inner(cfg) and cfg.current_loop_only


def _pabst(cfg) -> bool:
    return cfg.plant.model == "pabst"


def _mechanics(cfg) -> bool:
    """The sphere moves by eqs. 57-58 (not the random position that drives the current loop of Figure 16)."""
    return not (cfg.current_loop_only and cfg.drive.mode == "random")


def _follows_reference(cfg) -> bool:
    """Controllers that follow a reference (the TS fuzzy design regulates at y0; the open loop holds v_e)."""
    return cfg.architecture == "state_feedback" or _closed_inner(cfg)


def position_range(cfg) -> tuple[float, float]:
    """Range of the sphere position a reference may ask for (simulation coordinates, metres)."""
    plant = cfg.plant
    if plant.model == "pabst":
        return plant.D / 2, plant.x_max - plant.D / 2
    if plant.model == "specht":
        return plant.x_min, plant.x_max
    return plant.y_min, plant.y_max


def _travel_mm(cfg) -> tuple[float, float]:
    lo, hi = position_range(cfg)
    return math.ceil(lo * 1e4) / 1e4, math.floor(hi * 1e4) / 1e4  # within the travel, 0.1 mm


def _deviation(cfg) -> tuple[float, float]:
    lo, hi = position_range(cfg)
    span = round((hi - lo) / 4 * 1e3) / 1e3
    return -span, span


def _amplitude(cfg) -> tuple[float, float]:
    lo, hi = _travel_mm(cfg)
    return 0.0, max(1e-3, math.floor((hi - lo) / 4 * 1e3) / 1e3)


# --------------------------------------------------------------------------------------------
# the table
# --------------------------------------------------------------------------------------------
_DISCRETIZATIONS = (Choice(1, "Discretização 1 (eq. 41, posicional)", "Discretization 1 (eq. 41, position form)"),
                    Choice(2, "Discretização 2 (eqs. 42-45, incremental)", "Discretization 2 (eqs. 42-45, incremental form)"),
                    Choice(3, "Discretização 3 (eqs. 47-53, transformada Z)", "Discretization 3 (eqs. 47-53, Z transform)"))
_REF_KINDS = (Choice("constant", "constante", "constant"), Choice("step", "degrau", "step"),
              Choice("square", "onda quadrada", "square wave"), Choice("triangle", "onda triangular", "triangle wave"),
              Choice("sine", "senoide", "sine"))
_PREFILTERS = (Choice("auto", "o da tese para este controlador", "the thesis's for this controller"),
               Choice("none", "nenhum", "none"), Choice("first_order", "primeira ordem", "first order"),
               Choice("hz", "H_z (cancela os zeros do PID)", "H_z (cancels the PID's zeros)"))

CONTROLS: tuple[Control, ...] = (
    # -- controller: sampling and limits (every lab) ----------------------------------------------------
    Control("sampling.f0", "Taxa de amostragem f0", "Sampling rate f0", "slider", "controller", "sampling",
            unit="Hz", step=50.0, bounds=lambda cfg: (200.0, min(20000.0, math.floor(1.0 / cfg.integration.dt / 50) * 50))),
    Control("limits.v_max", "Limite de tensão v_max", "Voltage limit v_max", "slider", "controller", "sampling",
            unit="V", min=1.0, max=200.0, step=1.0),
    Control("inner.open_loop_x_e", "Tensão de equilíbrio de x_e", "Equilibrium voltage of x_e", "slider",
            "controller", "open_loop", unit="mm", scale=1e3, step=0.1, bounds=_travel_mm, applies=_open_loop,
            hint_pt="a bobina fica na tensão v_e = R i_e(x_e) desta posição (malha aberta, Figura 11)",
            hint_en="the coil is held at the voltage v_e = R i_e(x_e) of this position (open loop, Figure 11)"),
    # -- controller: the inner current loop (Pabst 3.2.1) ----------------------------------------------
    Control("inner.discretization", "Discretização do PID", "PID discretization", "choice", "controller", "inner",
            choices=_DISCRETIZATIONS, applies=_closed_inner),
    Control("inner.literal_eq41", "Eq. 41 como impressa (sem o somatório)", "Eq. 41 as printed (no running sum)",
            "toggle", "controller", "inner", applies=_closed_inner,
            hint_pt="Discretização 1 com a integral sem o somatório, como a tese a imprime",
            hint_en="Discretization 1 with the integral missing its running sum, as the thesis prints it"),
    Control("inner.literal_eq53", "Eq. 53 como impressa (γ com T_i)", "Eq. 53 as printed (γ from T_i)",
            "toggle", "controller", "inner", applies=_closed_inner,
            hint_pt="Discretização 3 com γ calculado de T_i, como a tese imprime (a dedução dá T_1)",
            hint_en="Discretization 3 with γ from T_i, as the thesis prints it (the derivation gives T_1)"),
    Control("inner.anti_aliasing", "Filtro anti-aliasing da corrente (eq. 75)", "Current anti-aliasing filter (eq. 75)",
            "toggle", "controller", "inner", applies=_closed_inner),
    Control("inner.anti_windup", "Anti-windup (guardar v saturada)", "Anti-windup (keep the saturated v)",
            "toggle", "controller", "inner", applies=_closed_inner,
            hint_pt="desligado: o somatório (Discretização 1) e a recursão (2, 3) acumulam o erro enquanto v está no limite",
            hint_en="off: the sum (Discretization 1) and the recursion (2, 3) accumulate the error while v is at the limit"),
    Control("inner.settling_time", "Tempo de acomodação interno", "Inner settling time", "slider", "controller", "inner",
            unit="ms", scale=1e3, min=1.0, max=50.0, step=0.5, applies=_closed_inner),
    Control("inner.bandwidth_hz", "Banda interna f_b", "Inner bandwidth f_b", "slider", "controller", "inner",
            unit="Hz", min=10.0, max=1000.0, step=5.0, applies=_closed_inner),
    Control("inner.kp", "K_p da malha interna", "Inner-loop K_p", "number", "controller", "inner", unit="V/A",
            designed="gains.inner.kp", applies=_closed_inner),
    Control("inner.ti", "T_i da malha interna", "Inner-loop T_i", "number", "controller", "inner", unit="ms",
            scale=1e3, designed="gains.inner.ti", applies=_closed_inner),
    Control("inner.td", "T_d da malha interna", "Inner-loop T_d", "number", "controller", "inner", unit="ms",
            scale=1e3, designed="gains.inner.td", applies=_closed_inner),
    # -- controller: the outer position loop (Pabst 3.2.2) ----------------------------------------------
    Control("outer.kind", "Controlador de posição", "Position controller", "choice", "controller", "outer",
            choices=(Choice("pid", "PID", "PID"), Choice("pd", "PD", "PD"),
                     Choice("none", "nenhum (só a malha de corrente)", "none (the current loop alone)")),
            applies=_closed_inner, rebuild=True),
    Control("outer.settling_time", "Tempo de acomodação externo", "Outer settling time", "slider", "controller",
            "outer", unit="ms", scale=1e3, min=20.0, max=1000.0, step=5.0, applies=_outer),
    Control("outer.overshoot", "Sobressinal especificado (PD)", "Specified overshoot (PD)", "slider", "controller",
            "outer", unit="%", scale=100.0, min=0.5, max=40.0, step=0.5,
            applies=lambda cfg: _outer(cfg) and cfg.outer.kind == "pd"),
    Control("outer.x_filter", "Filtro de x antes da amostragem", "Low-pass on x before sampling", "toggle",
            "controller", "outer", applies=_outer),
    Control("outer.tau_x", "τ do filtro de x", "x filter τ", "number", "controller", "outer", unit="ms", scale=1e3,
            min=0.01, max=1000.0, designed="gains.outer.tau_x",
            applies=lambda cfg: _outer(cfg) and cfg.outer.x_filter,
            hint_pt="projetado: 1/ω_b da malha externa fechada (seção 3.2.2; o botão «Voltar aos ganhos projetados»"
                    " o restaura); menor: menos atraso, menos filtragem",
            hint_en="designed: 1/ω_b of the closed outer loop (section 3.2.2; «Back to the designed gains» restores"
                    " it); smaller: less lag, less filtering"),
    Control("outer.kp", "K_p da malha externa", "Outer-loop K_p", "number", "controller", "outer", unit="1/s²",
            designed="gains.outer.kp", applies=_outer),
    Control("outer.ti", "T_i da malha externa", "Outer-loop T_i", "number", "controller", "outer", unit="ms",
            scale=1e3, designed="gains.outer.ti", applies=lambda cfg: _outer(cfg) and cfg.outer.kind == "pid"),
    Control("outer.td", "T_d da malha externa", "Outer-loop T_d", "number", "controller", "outer", unit="ms",
            scale=1e3, designed="gains.outer.td", applies=_outer),
    Control("compensator.mass", "Massa que a linearização supõe (eq. 36)", "Mass the linearization assumes (eq. 36)",
            "number", "controller", "compensator", unit="g", scale=1e3, min=0.01, max=1e4, designed="plant.mass",
            applies=_outer),
    Control("compensator.k", "Constante k que a linearização supõe (eq. 36)", "Constant k the linearization assumes (eq. 36)",
            "number", "controller", "compensator", unit="×10⁻⁶ N·m²/A²", scale=1e6, min=1e-3, max=1e6,
            designed="plant.k", applies=_outer),
    # -- controller: state feedback (Specht 2025) ---------------------------------------------------------
    Control("state_feedback.settling_time", "Tempo de acomodação t_a", "Settling time t_a", "slider", "controller",
            "state_feedback", unit="s", min=0.05, max=3.0, step=0.01,
            applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("state_feedback.design", "Método de projeto", "Design method", "choice", "controller", "state_feedback",
            choices=(Choice("place", "alocação de polos", "pole placement"), Choice("lqr", "LQR", "LQR")),
            applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("state_feedback.poles", "Polos de K (vazio: de t_a)", "Poles of K (empty: from t_a)", "numbers",
            "controller", "state_feedback", unit="1/s", applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("state_feedback.k", "Ganho K (vazio: o projetado)", "Gain K (empty: the designed one)", "numbers",
            "controller", "state_feedback", designed="gains.K",
            applies=lambda cfg: cfg.architecture == "state_feedback",
            hint_pt="três números separados por ponto e vírgula, na ordem dos estados",
            hint_en="three numbers separated by semicolons, in the order of the states"),
    Control("state_feedback.alpha", "Ganho de referência α (vazio: o projetado)", "Reference gain α (empty: the designed one)",
            "numbers", "controller", "state_feedback", designed="gains.alpha", count=1,
            applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("observer.enabled", "Observador de Luenberger", "Luenberger observer", "toggle", "controller", "observer",
            applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("observer.time_factor", "t_obs / t_a", "t_obs / t_a", "slider", "controller", "observer",
            min=0.1, max=2.0, step=0.05, applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("observer.initial", "Estimativa inicial x̂(0)", "Initial estimate x̂(0)", "choice", "controller", "observer",
            choices=(Choice("plant", "x̂(0) = x(0) (cenário 1)", "x̂(0) = x(0) (scenario 1)"),
                     Choice("zero", "x̂(0) = 0 (cenário 2)", "x̂(0) = 0 (scenario 2)")),
            applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("observer.poles", "Polos de L (vazio: de t_obs)", "Poles of L (empty: from t_obs)", "numbers",
            "controller", "observer", unit="1/s", applies=lambda cfg: cfg.architecture == "state_feedback"),
    # -- controller: TS fuzzy by LMIs (Elias et al. 2016) ---------------------------------------------------
    Control("fuzzy.theorem", "Teorema do projeto", "Design theorem", "choice", "controller", "fuzzy",
            choices=(Choice("2.1", "Teorema 2.1 (só atenuação γ)", "Theorem 2.1 (attenuation γ only)"),
                     Choice("2.2", "Teorema 2.2 (γ com limite de ganho β)", "Theorem 2.2 (γ with gain bound β)")),
            applies=lambda cfg: cfg.architecture == "ts_fuzzy"),
    Control("fuzzy.gains", "Ganhos", "Gains", "choice", "controller", "fuzzy",
            choices=(Choice("designed", "os do nosso projeto (LMI)", "ours (LMI design)"),
                     Choice("printed", "os impressos na Tabela 1", "those printed in Table 1")),
            applies=lambda cfg: cfg.architecture == "ts_fuzzy"),
    Control("fuzzy.gamma", "Atenuação γ", "Attenuation γ", "slider", "controller", "fuzzy", min=0.1, max=5.0,
            step=0.01, applies=lambda cfg: cfg.architecture == "ts_fuzzy"),
    Control("fuzzy.beta", "Limite de ganho β", "Gain bound β", "slider", "controller", "fuzzy", min=10.0, max=1000.0,
            step=5.0, applies=lambda cfg: cfg.architecture == "ts_fuzzy"),
    Control("fuzzy.sigma", "σ (X > σ I)", "σ (X > σ I)", "slider", "controller", "fuzzy", min=0.01, max=2.0,
            step=0.01, applies=lambda cfg: cfg.architecture == "ts_fuzzy"),
    Control("fuzzy.offset_w", "O controlador conhece w(t) (eq. 10)", "The controller knows w(t) (eq. 10)", "toggle",
            "controller", "fuzzy", applies=lambda cfg: cfg.architecture == "ts_fuzzy",
            hint_pt="i0² da eq. 10 contém a força da base w(t): uma compensação direta da vibração",
            hint_en="i0² of eq. 10 contains the base force w(t): a feedforward of the vibration"),
    Control("fuzzy.offset_mass", "Massa que o i0² supõe (eq. 9)", "Mass i0² assumes (eq. 9)", "number", "controller",
            "fuzzy", unit="g", scale=1e3, min=1.0, max=1e4, designed="plant.mass",
            applies=lambda cfg: cfg.architecture == "ts_fuzzy",
            hint_pt="a massa do i0² de equilíbrio (35 g: a nominal do artigo); a da esfera (Perturbações › Planta):"
                    " o controlador a pesa",
            hint_en="the mass in the equilibrium i0² (35 g: the paper's nominal); the sphere's own (Disturbances ›"
                    " Plant): the controller weighs it"),
    # -- reference --------------------------------------------------------------------------------------------
    Control("digital.adc_bits", "Resolução do ADC de x e i (0: ideal)", "ADC resolution of x and i (0: ideal)", "slider",
            "controller", "digital", unit="bits", min=0, max=16, step=1, applies=_closed_inner,
            hint_pt="x em [0, 80 mm], i em [-5, 5] A", hint_en="x in [0, 80 mm], i in [-5, 5] A"),
    Control("digital.dac_bits", "Resolução da tensão de saída (0: ideal)", "Output voltage resolution (0: ideal)",
            "slider", "controller", "digital", unit="bits", min=0, max=16, step=1, applies=_closed_inner,
            hint_pt="sobre [-v_max, v_max]", hint_en="over [-v_max, v_max]"),
    Control("digital.delay", "Atraso de cálculo de uma amostra", "One sample of computation delay", "toggle",
            "controller", "digital", applies=_closed_inner,
            hint_pt="a tensão calculada em n T0 só vale a partir de (n+1) T0",
            hint_en="the voltage computed at n T0 acts from (n+1) T0 on"),
    Control("digital.jitter", "Jitter da amostragem (desvio padrão)", "Sampling jitter (standard deviation)", "slider",
            "controller", "digital", unit="% T0", scale=100.0, min=0.0, max=25.0, step=0.5, applies=_closed_inner),
    Control("law.output", "A lei define", "The law sets", "choice", "controller", "law",
            choices=(Choice("v", "v: o controlador inteiro (tensão na bobina)", "v: the whole controller (coil voltage)"),
                     Choice("u", "u: só a malha externa (eq. 36 e o PID interno ficam)",
                            "u: the outer loop only (eq. 36 and the inner PID stay)")),
            applies=_outer),
    Control("law.source", "Lei de controle (roda a cada amostra T0)", "Control law (runs every sample T0)", "law",
            "controller", "law", applies=_cascade,
            hint_pt="Veja docs/control-law.md; Aplicar compila e roda a lei", hint_en="See docs/control-law.md; Apply compiles and runs it"),
    Control("reference.kind", "Forma da referência", "Reference profile", "choice", "reference", "reference",
            choices=_REF_KINDS, applies=_follows_reference),
    Control("reference.mean", "Valor médio", "Mean", "slider", "reference", "reference", unit="mm", scale=1e3,
            step=0.1, bounds=_travel_mm, applies=_outer),
    Control("reference.mean", "Valor médio", "Mean", "slider", "reference", "reference", unit="A",
            min=-2.0, max=2.0, step=0.01, applies=_current_only),
    Control("reference.mean", "Valor médio (desvio do ponto de operação)", "Mean (deviation from the operating point)",
            "slider", "reference", "reference", unit="mm", scale=1e3, step=0.5, bounds=_deviation,
            applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("reference.amplitude", "Amplitude", "Amplitude", "slider", "reference", "reference", unit="mm",
            scale=1e3, step=0.1, bounds=_amplitude, applies=_outer),
    Control("reference.amplitude", "Amplitude", "Amplitude", "slider", "reference", "reference", unit="A",
            min=0.0, max=2.0, step=0.01, applies=_current_only),
    Control("reference.amplitude", "Amplitude", "Amplitude", "slider", "reference", "reference", unit="mm",
            scale=1e3, step=0.5, bounds=_deviation, applies=lambda cfg: cfg.architecture == "state_feedback"),
    Control("reference.frequency", "Frequência da referência", "Reference frequency", "slider", "reference",
            "reference", unit="Hz", min=0.1, max=50.0, step=0.1, applies=_follows_reference),
    Control("reference.step_time", "Instante do degrau", "Step time", "slider", "reference", "reference",
            unit="s", min=0.0, max=5.0, step=0.05, applies=_follows_reference),
    Control("reference.prefilter", "Filtro da referência", "Reference prefilter", "choice", "reference", "prefilter",
            choices=_PREFILTERS, applies=_outer),
    Control("reference.prefilter_tau", "Constante de tempo do filtro de 1ª ordem", "First-order prefilter time constant",
            "number", "reference", "prefilter", unit="ms", scale=1e3, min=0.01, max=1e5, designed="prefilter_tau",
            applies=_outer),
    # -- disturbances --------------------------------------------------------------------------------------------
    Control("disturbance.vibration_amplitude", "Vibração da base (amplitude da força)", "Base vibration (force amplitude)",
            "slider", "disturbance", "disturbance", unit="mN", scale=1e3, min=0.0, max=20.0, step=0.1, applies=_mechanics),
    Control("disturbance.vibration_frequency", "Frequência da vibração", "Vibration frequency", "slider",
            "disturbance", "disturbance", unit="Hz", min=0.5, max=500.0, step=0.5, applies=_mechanics),
    Control("disturbance.mass_factor", "Massa real / massa de projeto", "True mass / design mass", "slider",
            "disturbance", "disturbance", min=0.5, max=2.0, step=0.01,
            applies=lambda cfg: _pabst(cfg) and _mechanics(cfg)),
    Control("disturbance.noise_x", "Ruído do sensor de posição (desvio padrão)", "Position sensor noise (std. dev.)",
            "slider", "disturbance", "disturbance", unit="mm", scale=1e3, min=0.0, max=0.5, step=0.001, applies=_mechanics),
    Control("disturbance.noise_i", "Ruído do sensor de corrente (desvio padrão)", "Current sensor noise (std. dev.)",
            "slider", "disturbance", "disturbance", unit="mA", scale=1e3, min=0.0, max=50.0, step=0.1),
    Control("disturbance.tone_i", "Tom no sensor de corrente (amplitude)", "Tone on the current sensor (amplitude)",
            "slider", "disturbance", "tone", unit="mA", scale=1e3, min=0.0, max=200.0, step=1.0, applies=_closed_inner,
            hint_pt="uma senoide somada à corrente medida antes do filtro anti-aliasing H_f (eq. 75)",
            hint_en="a sinusoid added to the measured current before the anti-aliasing filter H_f (eq. 75)"),
    Control("disturbance.tone_x", "Tom no sensor de posição (amplitude)", "Tone on the position sensor (amplitude)",
            "slider", "disturbance", "tone", unit="mm", scale=1e3, min=0.0, max=1.0, step=0.01, applies=_outer,
            hint_pt="uma senoide somada à posição medida antes do filtro de x",
            hint_en="a sinusoid added to the measured position before the x filter"),
    Control("disturbance.tone_frequency", "Frequência do tom no sensor", "Sensor tone frequency", "slider",
            "disturbance", "tone", unit="Hz", min=10.0, max=10000.0, step=10.0, applies=_closed_inner),
    # -- plant and initial conditions -------------------------------------------------------------------------
    Control("plant.drag", "Modelo de arrasto", "Drag model", "choice", "disturbance", "plant",
            choices=(Choice("morrison", "Morrison (eqs. 25-29)", "Morrison (eqs. 25-29)"),
                     Choice("stokes", "Stokes (eq. 25)", "Stokes (eq. 25)"), Choice("none", "sem arrasto", "no drag")),
            applies=lambda cfg: _pabst(cfg) and _mechanics(cfg)),
    Control("plant.mass", "Massa da esfera", "Ball mass", "slider", "disturbance", "plant", unit="g", scale=1e3,
            min=10.0, max=60.0, step=0.1, applies=lambda cfg: cfg.plant.model == "elias"),
    Control("initial.x", "Posição inicial x(0) (vale ao Reiniciar)", "Initial position x(0) (on Reset)", "slider",
            "disturbance", "plant", unit="mm", scale=1e3, step=0.1, bounds=_travel_mm,
            applies=lambda cfg: _pabst(cfg) and _mechanics(cfg)),
)

#: labels of the control groups (folders of the lab's panel)
GROUPS = {
    "sampling": ("Amostragem e limites", "Sampling and limits"),
    "open_loop": ("Malha aberta", "Open loop"),
    "inner": ("Malha interna (corrente, PID)", "Inner loop (current, PID)"),
    "outer": ("Malha externa (posição)", "Outer loop (position)"),
    "compensator": ("Linearização por realimentação (eq. 36)", "Feedback linearization (eq. 36)"),
    "state_feedback": ("Realimentação de estados", "State feedback"),
    "observer": ("Observador", "Observer"),
    "fuzzy": ("Fuzzy TS (LMI)", "TS fuzzy (LMI)"),
    "reference": ("Referência", "Reference"),
    "prefilter": ("Filtro da referência", "Reference prefilter"),
    "disturbance": ("Perturbações", "Disturbances"),
    "tone": ("Tom no sensor (antes do filtro analógico)", "Sensor tone (before the analog filter)"),
    "plant": ("Planta e condição inicial", "Plant and initial condition"),
    "digital": ("Implementação digital (ADC, DAC, atraso, jitter)", "Digital implementation (ADC, DAC, delay, jitter)"),
    "law": ("Meu controlador (lei de controle)", "My controller (control law)"),
}

#: the designed-gains buttons: what each resets to the design (disabled if any of its keys is locked)
DESIGNED_GAINS = {"inner": ("inner.kp", "inner.ti", "inner.td"), "outer": ("outer.kp", "outer.ti", "outer.td", "outer.tau_x"),
                  "state_feedback": ("state_feedback.k", "state_feedback.alpha")}


def controls_for(cfg) -> list[Control]:
    """The controls that act in this configuration, in the table's order (one per key)."""
    out, seen = [], set()
    for c in CONTROLS:
        if c.key not in seen and c.applies(cfg):
            out.append(c)
            seen.add(c.key)
    return out


def control_for(cfg, key: str) -> Control | None:
    """The control of ``key`` in this configuration, or None if the lab shows none for it."""
    return next((c for c in controls_for(cfg) if c.key == key), None)


def any_control(key: str) -> Control | None:
    """The first control of ``key`` in any configuration (for its label where no configuration is at hand)."""
    return next((c for c in CONTROLS if c.key == key), None)


def label_of(key: str, lang: str = "pt", cfg=None) -> str:
    """A student's name for a configuration key: its control's label (never the raw key when one exists)."""
    c = (control_for(cfg, key) if cfg is not None else None) or any_control(key)
    return c.label(lang) if c is not None else key


_RUN_KEYS = {"duration": ("Duração da corrida", "Run length", "s")}  # set by a step, not by a control


def setting_text(key: str, value: Any, lang: str = "pt", cfg=None) -> str:
    """One setting as a student reads it: ``Limite de tensão v_max: 10 V`` (never the raw key when a
    control or a run setting names it; an unknown key is shown as ``key = value``)."""
    c = (control_for(cfg, key) if cfg is not None else None) or any_control(key)
    if c is not None:
        return f"{c.label(lang)}: {c.shown(value, lang)}"
    if key in _RUN_KEYS and isinstance(value, (int, float)):
        pt, en, unit = _RUN_KEYS[key]
        return f"{en if lang == 'en' else pt}: {format_number(float(value), lang)} {unit}"
    return f"{key} = {value}"


def controls_json(cfg) -> dict:
    """``{"controls": [{"key", "label": {"pt", "en"}, "unit", "kind", "min", "max", "step", "choices", ...}]}``."""
    items = []
    for c in controls_for(cfg):
        lo, hi = c.range(cfg)
        items.append({"key": c.key, "label": {"pt": c.pt, "en": c.en}, "unit": c.unit, "kind": c.kind,
                      "tab": c.tab, "group": c.group, "scale": c.scale, "min": lo, "max": hi, "step": c.step,
                      "choices": [{"value": ch.value, "label": {"pt": ch.pt, "en": ch.en}} for ch in c.choices],
                      "designed": c.designed, "hint": {"pt": c.hint_pt, "en": c.hint_en}})
    return {"controls": items}
