"""The worksheet file format: TOML front matter between ``+++`` lines, then Markdown step texts.

A worksheet file ``labs/NAME.md``::

    +++
    id = "pabst-1-open-loop"
    title.pt = "..."          # every text in both languages: .pt (pt-BR) and .en
    title.en = "..."
    source = "Pabst (2018)"
    section = "1, 3.1; Figure 11"
    preset = "pabst-open-loop"
    open = ["initial.x"]       # controls the student may move (dotted keys of maglev.config)
    [set]                       # starting values, merged over the preset: the reference configuration
    "initial.x" = 0.0199

    [[steps]]
    id = "unstable"
    title.pt = "..."
    title.en = "..."
    do.pt = ["..."]            # things to do in the live lab
    do.en = ["..."]
    set = { "initial.x" = 0.0201 }   # applied when the student enters the step (and to its answers)
    reproduce = "pabst-figure-11"    # a registered figure/table of the source, shown beside the run

    [[steps.questions]]
    id = "direction"
    kind = "number"            # number | choice | measure | controller (the student writes a law) | text (graded by hand)
    prompt.pt = '...$i_e$...'  # LaTeX is kept verbatim: use single quotes for text with backslashes
    prompt.en = '...'
    unit = "A"
    tolerance = 0.02           # relative (default 2 %; 10 % for measure)
    answer = { compute = "equilibrium_current", args = { x_e = 0.02 } }
    hints.pt = ["..."]
    hints.en = ["..."]
    +++

    ::: intro pt
    Texto de abertura, com $$f_{mag} = \\frac{i^2}{2}\\frac{dL}{dx}$$ ...
    ::: intro en
    Opening text ...
    ::: unstable pt
    Texto do passo ...
    ::: unstable en
    Step text ...

The expected answer is never a typed number: ``answer`` names one source (``design``, ``paper_check``,
``simulate`` or ``compute``), evaluated when the worksheet loads (see :mod:`maglev.labs.compute`).
"""

from __future__ import annotations

import re
import tomllib
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator

from maglev.labs.messages import clean_loc, is_portuguese, schema_problem, toml_problem
from maglev.law import example

TEXT_MAX = 4000  #: the longest answer to a free-text question (kind = "text"), in characters
ID_RE = r"^[a-z0-9][a-z0-9_-]{0,63}$"


class LabError(ValueError):
    """A worksheet could not be loaded; ``problems`` are ``file:line: message`` strings."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


class Refusal(ValueError):
    """A validator's refusal in both languages: ``str()`` is the English, ``pt`` the Portuguese
    (labs check shows ``pt [en: English]`` on a Portuguese worksheet, maglev/labs/messages.py)."""

    def __init__(self, en: str, pt: str):
        super().__init__(en)
        self.pt = pt


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=False)


class Text(_M):
    """A text in both languages (Markdown with LaTeX kept verbatim)."""

    pt: str = Field(min_length=1)
    en: str = Field(min_length=1)

    def get(self, lang: str) -> str:
        return self.en if lang == "en" else self.pt


class TextList(_M):
    """A list of texts in both languages, item by item."""

    pt: list[str]
    en: list[str]

    @model_validator(mode="after")
    def _same_length(self):
        if len(self.pt) != len(self.en):
            raise Refusal(f"missing translation: {len(self.pt)} items in .pt but {len(self.en)} in .en",
                          f"falta a tradução: {len(self.pt)} itens em .pt mas {len(self.en)} em .en")
        if any(not s.strip() for s in self.pt + self.en):
            raise Refusal("empty item", "um item está vazio")
        return self

    def get(self, lang: str) -> list[str]:
        return list(self.en if lang == "en" else self.pt)


SIM_STATS = ("mean", "std", "min", "max", "peak", "final", "rms", "power", "p2p", "dominant_frequency",
             "settling_time", "overshoot")


class AnswerSpec(_M):
    """Where an expected answer comes from: exactly one of ``design``, ``paper_check``, ``simulate``, ``compute``.

    * ``design = "gains.inner.kp"`` — a value of the design report (``gains.``, ``figures.``, ``poles.``);
    * ``paper_check = "PD zeta (3 % overshoot)"`` with ``field = "computed" | "paper" | "agrees"``;
    * ``simulate = "P_ei"`` (a run metric, e.g. ``P_ex``, ``contacts``, ``step.overshoot``) or
      ``simulate = "std(x)"`` (a statistic of a recorded signal: mean, std, min, max, peak, final, rms,
      power, p2p, dominant_frequency, settling_time, overshoot) over ``window = [t0, t1]``;
    * ``compute = "equilibrium_current"`` with ``args = { x_e = 0.02 }`` — a named computation
      registered in :mod:`maglev.labs.compute`; ``args = { x_e = "@reference.mean" }`` passes a setting's
      value (the student's own where the worksheet varies it).

    ``set`` adds question-specific overrides to the reference configuration; ``duration`` is the
    simulated time; ``scale`` multiplies a number (e.g. 1000 for m -> mm); ``greater_than`` /
    ``less_than`` turn it into true/false (for yes/no choices).
    """

    design: str | None = None
    paper_check: str | None = None
    field: Literal["computed", "paper", "agrees"] = "computed"
    simulate: str | None = None
    compute: str | None = None
    args: dict[str, Any] = Field(default_factory=dict)
    set: dict[str, Any] = Field(default_factory=dict)
    duration: float | None = Field(None, gt=0, le=60)
    window: list[float] | None = None
    f_min: float = Field(0.0, ge=0)
    scale: float = 1.0
    greater_than: float | None = None  #: turn the number into true/false: value > this
    less_than: float | None = None  #: turn the number into true/false: value < this

    @model_validator(mode="after")
    def _one_source(self):
        given = [k for k in ("design", "paper_check", "simulate", "compute") if getattr(self, k) is not None]
        if len(given) != 1:
            raise Refusal("an answer names exactly one of design, paper_check, simulate, compute"
                          f" (got {', '.join(given) or 'none'})",
                          "uma resposta diz exatamente uma fonte: design, paper_check, simulate ou compute"
                          f" (recebido: {', '.join(given) or 'nenhuma'})")
        if self.window is not None and not (1 <= len(self.window) <= 2):
            raise Refusal("window = [t0] or [t0, t1] in seconds", "window = [t0] ou [t0, t1] em segundos")
        for k, v in self.args.items():
            if not isinstance(v, (int, float, str, bool)):
                raise Refusal(f"args.{k}: only numbers, text and true/false are allowed",
                              f"args.{k}: só números, textos e true/false")
        return self

    @field_validator("set", mode="before")
    @classmethod
    def _flatten(cls, v):
        return flatten(v) if isinstance(v, dict) else v


class Choice(_M):
    id: str = Field(pattern=ID_RE)
    label: Text
    value: AnswerSpec | None = None  #: with the question's ``pick``: the option whose value is max/min/true


class Criterion(_M):
    """One test a submitted control law's run must pass (a ``controller`` question): exactly one of

    * ``levitates = true``: the sphere never touches the coil, never falls, the run never stops;
    * ``simulate = "P_ex"`` (a run metric) or ``"settling_time(x)"`` (a statistic of a signal, as an
      answer's ``simulate``, over ``window``) with ``max`` and/or ``min``;
    * ``matches = "built-in"``: the ``signals`` of the step's own built-in controller, same scenario,
      within ``tolerance`` (relative to each signal's largest magnitude).
    """

    levitates: bool | None = None
    simulate: str | None = None
    window: list[float] | None = None
    f_min: float = Field(0.0, ge=0)
    max: float | None = None
    min: float | None = None
    matches: Literal["built-in"] | None = None
    signals: list[str] = Field(default_factory=lambda: ["x", "i", "v"])
    tolerance: float = Field(1e-6, gt=0, le=10)
    name: Text | None = None  #: the quantity in words, e.g. "erro médio de corrente" (else a default name)

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("levitates", "simulate", "matches") if getattr(self, k) is not None]
        if len(given) != 1:
            raise Refusal("a criterion names exactly one of levitates, simulate, matches"
                          f" (got {', '.join(given) or 'none'})",
                          "um critério diz exatamente um de levitates, simulate, matches"
                          f" (recebido: {', '.join(given) or 'nenhum'})")
        if self.simulate is not None and self.max is None and self.min is None:
            raise Refusal(f"criterion simulate = '{self.simulate}' needs max and/or min",
                          f"o critério simulate = '{self.simulate}' precisa de max e/ou min")
        if self.levitates is False:
            raise Refusal("levitates = true (a criterion that the sphere falls is not one)",
                          "levitates = true (que a esfera caia não é um critério)")
        return self


class Question(_M):
    id: str = Field(pattern=ID_RE)
    kind: Literal["number", "choice", "measure", "controller", "text"]
    prompt: Text
    unit: str = ""
    tolerance: float | None = Field(None, gt=0, le=10, description="relative tolerance (default 0.02; measure 0.10)")
    abs_tolerance: float = Field(0.0, ge=0, description="absolute tolerance, added to the relative one")
    answer: AnswerSpec | str | None = None  #: a str: a choice question's fixed right answer, a choice id
    choices: list[Choice] = Field(default_factory=list)
    pick: Literal["max", "min", "true"] | None = None
    readout: str | None = Field(None, description="measure: the live signal or readout to read the value from")
    hints: TextList | None = None
    explain: Text | None = None
    points: float = Field(1.0, ge=0, le=100)
    lab: Literal["read", "conceal"] | None = Field(
        None, description="a quantity the lab itself shows (the design panel's gains, the paper check): 'read' it"
                          " there, or 'conceal' it in this step's lab until the student moves on")
    criteria: list[Criterion] = Field(default_factory=list, description="controller: what the law's run must pass")
    output: Literal["v", "u"] = Field("v", description="controller: what the law sets (maglev/law.py)")
    duration: float | None = Field(None, gt=0, le=5, description="controller: simulated seconds of the graded run")
    starter: str = Field("", max_length=10_000, description="controller: the text the editor starts with")
    solution: str = Field("", max_length=10_000, description="controller: a law that passes (never shown to a"
                          " student; labs check runs it): its text, or 'shipped:NAME' for maglev/laws/NAME.law")
    max_length: int = Field(TEXT_MAX, ge=1, le=TEXT_MAX, description="text: the longest answer accepted (characters)")
    attempts: int | None = Field(None, ge=1, le=100, description="wrong tries allowed (text: submissions); then refused"
                                 " (default: the header's; a choice between two options, 1)")
    points_per_attempt: list[float] | None = Field(None, description="fractions of the points for a right answer at"
                                                   " try 1, 2, ... (the last holds on); default: the header's; a"
                                                   " choice, 0 after (options - 1) wrong tries; else full points")
    own: dict[str, list[float]] = Field(default_factory=dict, description="number/measure: settings the student"
                                        " chooses in the lab within [lo, hi]; the answer is computed for the choice")
    predicts: str | None = Field(None, pattern=r"^[a-z0-9][a-z0-9_-]*(/[a-z0-9][a-z0-9_-]*)?$",
                                 description="a prediction: the measure or number question, later in the worksheet,"
                                 " that measures what this one predicts ('qid' in this step, or 'step/qid'); labs"
                                 " check flags a pair whose measurement would accept the predicted value")
    rubric: Text | None = Field(None, description="text: what a full answer says, for the teacher who grades it"
                                " (shown on the grading page, never to a student)")

    @field_validator("points_per_attempt")
    @classmethod
    def _scale(cls, v):
        return check_points_per_attempt(v)

    def solution_text(self) -> str:
        """The solution's law text (a shipped law by name, or the text itself)."""
        if self.solution.startswith("shipped:"):
            return example(self.solution.removeprefix("shipped:"))
        return self.solution

    @field_validator("answer", mode="before")
    @classmethod
    def _fixed_or_spec(cls, v):  # a number is never typed in: the answer is computed (or a choice's id)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            raise Refusal(f"answer = {v!r}: an expected number is computed, never typed: answer = {{ compute = ... }}"
                          " (or design, paper_check, simulate); a choice question may give its right choice's id,"
                          ' answer = "id"',
                          f"answer = {v!r}: o número esperado é calculado, nunca digitado: answer = {{ compute = ... }}"
                          " (ou design, paper_check, simulate); uma pergunta choice pode dar o id da alternativa"
                          ' certa, answer = "id"')
        return v

    @property
    def fixed(self) -> str | None:
        """A choice question's fixed right answer (``answer = "f4k"``), else None."""
        return self.answer if isinstance(self.answer, str) else None

    @property
    def spec(self) -> AnswerSpec | None:
        """The answer to compute (None for a fixed choice, a text or a controller question)."""
        return self.answer if isinstance(self.answer, AnswerSpec) else None

    @model_validator(mode="after")
    def _consistent(self):
        for k, v in self.own.items():
            if len(v) != 2 or not v[0] <= v[1]:
                raise Refusal(f"own: '{k}' = [lo, hi] with lo <= hi (got {v})",
                              f"own: '{k}' = [lo, hi] com lo <= hi (recebido {v})")
        if self.own and self.kind not in ("number", "measure", "choice"):
            raise Refusal(f"own: a {self.kind} question has no expected answer to compute for the student's setting",
                          f"own: uma pergunta {self.kind} não tem resposta esperada a calcular para o ajuste do aluno")
        if self.fixed is not None and self.kind != "choice":
            raise Refusal(f'answer = "{self.fixed}": a fixed answer (answer = "id") is only for a choice question;'
                          f" a {self.kind} question computes its answer: answer = {{ compute = ... }}",
                          f'answer = "{self.fixed}": uma resposta fixa (answer = "id") só existe numa pergunta choice;'
                          f" uma pergunta {self.kind} calcula a sua: answer = {{ compute = ... }}")
        if self.kind == "text" and self.points_per_attempt is not None:  # the teacher gives its points by hand
            raise Refusal("a text question is graded by hand: no points_per_attempt",
                          "uma pergunta text é corrigida à mão: sem points_per_attempt")
        if self.rubric is not None and self.kind != "text":
            raise Refusal(f"rubric: only a text question is graded by hand (this one is {self.kind})",
                          f"rubric: só uma pergunta text é corrigida à mão (esta é {self.kind})")
        if self.predicts is not None and self.kind not in ("number", "choice"):
            raise Refusal(f"predicts: a prediction is a number or choice question (this one is {self.kind})",
                          f"predicts: uma previsão é uma pergunta number ou choice (esta é {self.kind})")
        if self.kind == "text":  # free text, graded by hand in /instructor: nothing to compute or compare
            if self.answer is not None or self.choices or self.pick or self.criteria:
                raise Refusal("a text question is graded by hand: no answer, choices, pick or criteria",
                              "uma pergunta text é corrigida à mão: sem answer, choices, pick ou criteria")
            return self
        if self.kind == "controller":
            if not self.criteria:
                raise Refusal("a controller question needs criteria = [ { ... } ]",
                              "uma pergunta controller precisa de criteria = [ { ... } ]")
            if self.answer is not None or self.choices or self.pick:
                raise Refusal("a controller question has criteria, no answer, choices or pick",
                              "uma pergunta controller tem criteria, e não answer, choices ou pick")
            return self
        if self.criteria:
            raise Refusal(f"a {self.kind} question has no criteria (they grade a controller question)",
                          f"uma pergunta {self.kind} não tem criteria (eles corrigem uma pergunta controller)")
        if self.kind in ("number", "measure"):
            if self.answer is None:
                raise Refusal(f"a {self.kind} question needs an answer = {{ ... }}",
                              f"uma pergunta {self.kind} precisa de uma resposta: answer = {{ ... }}")
            if self.choices or self.pick:
                raise Refusal(f"a {self.kind} question has no choices or pick",
                              f"uma pergunta {self.kind} não tem choices nem pick")
        else:
            if len(self.choices) < 2:
                raise Refusal("a choice question needs at least two choices",
                              "uma pergunta choice precisa de pelo menos duas alternativas")
            ids = [c.id for c in self.choices]
            if len(set(ids)) != len(ids):
                raise Refusal("choice ids must be unique", "os ids das alternativas devem ser únicos")
            valued = [c.value is not None for c in self.choices]
            if self.pick is not None:
                if self.answer is not None or not all(valued):
                    raise Refusal("with pick, every choice has a value = { ... } and the question no answer",
                                  "com pick, toda alternativa tem value = { ... } e a pergunta não tem answer")
            elif self.answer is None or any(valued):
                raise Refusal('a choice question needs either answer = "id" (its right choice), answer = { ... }'
                              " (computing a choice id or true/false) or pick = 'max' | 'min' | 'true' with a value"
                              " on every choice",
                              'uma pergunta choice precisa de answer = "id" (a alternativa certa), answer = { ... }'
                              " (que calcula o id de uma alternativa ou verdadeiro/falso) ou pick = 'max' | 'min' |"
                              " 'true' com value em toda alternativa")
        return self  # a fixed answer that is no choice id: labs check names it at its line (core.py)

    @property
    def rel_tol(self) -> float:
        return self.tolerance if self.tolerance is not None else (0.10 if self.kind == "measure" else 0.02)


class Step(_M):
    id: str = Field(pattern=ID_RE)
    title: Text
    do: TextList | None = None
    set: dict[str, Any] = Field(default_factory=dict)
    open: list[str] = Field(default_factory=list, description="controls opened in this step, besides the header's")
    close: list[str] = Field(default_factory=list, description="controls of the header's open locked in this step")
    paused: bool = Field(False, description="the step's lab opens paused at t = 0 until the student presses Rodar"
                                            " (a step that asks for a prediction before the run)")
    reproduce: str | None = None
    questions: list[Question] = Field(default_factory=list)

    @field_validator("set", mode="before")
    @classmethod
    def _flatten(cls, v):
        return flatten(v) if isinstance(v, dict) else v

    def conceals(self) -> bool:
        """A question of this step asks for a value the lab's design panel shows (``lab = "conceal"``)."""
        return any(q.lab == "conceal" for q in self.questions)

    @model_validator(mode="after")
    def _unique(self):
        ids = [q.id for q in self.questions]
        if len(set(ids)) != len(ids):
            raise Refusal("question ids must be unique within a step", "os ids das perguntas devem ser únicos na etapa")
        return self


class Variation(_M):
    """A value that differs per student (the header's ``vary``): exactly one of

    * ``scale = [0.9, 1.1]``: the reference value (preset, then the header's ``set``) times a factor drawn in
      [0.9, 1.1];
    * ``range = [0.015, 0.025]``: a value drawn in [lo, hi];
    * ``among = [0.015, 0.018, 0.02]``: one of these (numbers, text or true/false).

    Drawn numbers are rounded to ``digits`` significant digits (what the student reads is what the
    engine runs). ``name`` (and ``unit``, ``factor``: shown = value x factor) is how the student reads it;
    needed where the lab has no control for the key (its control's label and unit otherwise).
    """

    scale: list[float] | None = None
    range: list[float] | None = None
    among: list[float | str | bool] | None = None
    digits: int = Field(3, ge=1, le=8)
    name: Text | None = None
    unit: str = ""
    factor: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _one(self):
        given = [k for k in ("scale", "range", "among") if getattr(self, k) is not None]
        if len(given) != 1:
            raise Refusal("a variation names exactly one of scale = [lo, hi], range = [lo, hi], among = [a, b, ...]"
                          f" (got {', '.join(given) or 'none'})",
                          "uma variação diz exatamente um de scale = [lo, hi], range = [lo, hi], among = [a, b, ...]"
                          f" (recebido: {', '.join(given) or 'nenhum'})")
        for k in ("scale", "range"):
            v = getattr(self, k)
            if v is not None and (len(v) != 2 or not v[0] < v[1]):
                raise Refusal(f"{k} = [lo, hi] with lo < hi (got {v})", f"{k} = [lo, hi] com lo < hi (recebido {v})")
        if self.scale is not None and self.scale[0] <= 0:
            raise Refusal(f"scale = [lo, hi] are factors > 0 (got {self.scale})",
                          f"scale = [lo, hi] são fatores > 0 (recebido {self.scale})")
        if self.among is not None and len(self.among) < 2:
            raise Refusal("among = [a, b, ...] needs at least two values", "among = [a, b, ...] precisa de dois valores ou mais")
        return self

    def pick(self, u: float, reference: Any) -> Any:
        """The value for a uniform draw ``u`` in [0, 1) (``reference``: the value without variation)."""
        if self.among is not None:
            return self.among[min(int(u * len(self.among)), len(self.among) - 1)]
        lo, hi = self.scale if self.scale is not None else self.range
        v = lo + u * (hi - lo)
        if self.scale is not None:
            v *= float(reference)
        return float(f"{v:.{self.digits}g}")

    def corners(self, reference: Any) -> list[Any]:
        """The extreme values a student can get (labs check computes every answer at them)."""
        if self.among is not None:
            return list(self.among)
        return [self.pick(0.0, reference), self.pick(1.0 - 1e-12, reference)]


class Header(_M):
    id: str = Field(pattern=ID_RE)
    title: Text
    source: str = Field(min_length=1, max_length=200)
    section: Annotated[str, Field(min_length=1, max_length=200)] | Text  #: or section.pt / section.en
    preset: str = Field(min_length=1)
    open: list[str] = Field(default_factory=list)
    locked: list[str] = Field(default_factory=list)
    set: dict[str, Any] = Field(default_factory=dict)
    duration: float | None = Field(None, gt=0, le=60, description="simulated time of the answer runs (default: preset's)")
    summary: Text | None = None
    # the visibility window: draft, opens, due, closes; the rule is the methods below
    draft: bool = Field(False, description="a draft: not listed for the students and its page says it is not"
                        " published yet; the instructor sees it")
    order: int | None = Field(None, ge=0, le=100_000, description="place in the course: the landing page lists the"
                              " worksheets by order, then by file name, and numbers them")
    opens: datetime | None = Field(None, description="opening, with its UTC offset: before it the students do not see"
                                   " the worksheet listed and no answer is accepted")
    due: datetime | None = Field(None, description="deadline, with its UTC offset (2026-12-20T23:59:00-03:00):"
                                 " later answers are stored and marked late")
    closes: datetime | None = Field(None, description="hard close, with its UTC offset, not before due: later answers"
                                    " are refused and the page is read-only")
    attempts: int | None = Field(None, ge=1, le=100, description="wrong tries allowed per question (a question's"
                                 " own attempts wins)")
    points_per_attempt: list[float] | None = Field(None, description="each question's points_per_attempt unless"
                                                   " it sets its own (text questions aside)")
    vary: dict[str, Variation] = Field(default_factory=dict, description="values drawn per student (seeded by the"
                                       " student and the worksheet); every expected answer is computed for them")
    steps: list[Step] = Field(min_length=1)

    @field_validator("points_per_attempt")
    @classmethod
    def _scale(cls, v):
        return check_points_per_attempt(v)

    @field_validator("vary", mode="before")
    @classmethod
    def _flatten_vary(cls, v):  # "plant.m" = { ... } or [vary.plant] m = { ... }: both dotted keys
        if not isinstance(v, dict):
            return v
        out = {}

        def walk(d, prefix):
            for k, x in d.items():
                if isinstance(x, dict) and not ({"scale", "range", "among"} & set(x)):
                    walk(x, f"{prefix}{k}.")
                else:
                    out[f"{prefix}{k}"] = x
        walk(v, "")
        return out

    @field_validator("opens", "due", "closes")
    @classmethod
    def _due_has_offset(cls, v, info: ValidationInfo):
        k = info.field_name
        if v is not None and v.tzinfo is None:
            raise Refusal(f"{k} needs its UTC offset, e.g. {k} = 2026-12-20T23:59:00-03:00",
                          f"{k} precisa do fuso horário, ex.: {k} = 2026-12-20T23:59:00-03:00")
        if v is None:
            return v
        # opens < due <= closes (each against the earlier ones given; a field that failed is not in info.data)
        opens, due = info.data.get("opens"), info.data.get("due")
        if k in ("due", "closes") and opens is not None and v <= opens:
            what_en, what_pt = ("the deadline", "o prazo") if k == "due" else ("the hard close", "o encerramento")
            raise Refusal(f"{what_en} ({v:%Y-%m-%d %H:%M}) must come after the opening, opens ({opens:%Y-%m-%d %H:%M})",
                          f"{what_pt} ({v:%d/%m/%Y %H:%M}) deve vir depois da abertura, opens ({opens:%d/%m/%Y %H:%M})")
        if k == "closes" and due is not None and v < due:
            raise Refusal(f"the hard close ({v:%Y-%m-%d %H:%M}) cannot come before the deadline, due"
                          f" ({due:%Y-%m-%d %H:%M}): between the two, answers are accepted and marked late; for no"
                          " late answers, set closes equal to due",
                          f"o encerramento ({v:%d/%m/%Y %H:%M}) não pode vir antes do prazo, due ({due:%d/%m/%Y %H:%M}):"
                          " entre os dois, as respostas são aceitas e marcadas como atrasadas; para não aceitar"
                          " atrasos, use closes igual a due")
        return v

    # -- the visibility window: the one place of its rule (the routes, the landing page and the instructor's
    # pages ask these). ``now``: unix seconds or an aware datetime. ``due``: a student's own deadline (an
    # extension the instructor gave, app/progress.py), None for the worksheet's. An extension moves the hard
    # close by as much as it moves the deadline (closes + (due - self.due), never earlier than closes), so the
    # student keeps the class's late window; without a worksheet due, closes applies to max(closes, due).
    def conceals(self) -> bool:
        """Some step conceals a design value (:meth:`Step.conceals`): while the worksheet is open to the students
        the design report is the teacher's (app/labs.py ``concealing_worksheets``)."""
        return any(s.conceals() for s in self.steps)

    def is_listed(self, now) -> bool:
        """Shown to the students: not a draft, and opened."""
        return not self.draft and self.is_open(now)

    def is_open(self, now) -> bool:
        """Past ``opens`` (or none): the worksheet may be seen and answered (drafts aside: :meth:`is_listed`)."""
        return self.opens is None or _ts(now) >= self.opens.timestamp()

    def closes_for(self, due=None) -> datetime | None:
        """The hard close for a student whose own deadline is ``due`` (None: the worksheet's)."""
        if self.closes is None:
            return None
        if due is None:
            return self.closes
        due = due if isinstance(due, datetime) else datetime.fromtimestamp(float(due), tz=self.closes.tzinfo)
        if self.due is not None and due > self.due:
            return self.closes + (due - self.due)
        return max(self.closes, due)

    def is_closed(self, now, due=None) -> bool:
        """Past the hard close (:meth:`closes_for`): no answer is accepted."""
        c = self.closes_for(due)
        return c is not None and _ts(now) > c.timestamp()

    def is_late(self, now, due=None) -> bool:
        """Past the deadline (the student's own ``due``, else the worksheet's): accepted and marked late."""
        d = self.due if due is None else due
        return d is not None and _ts(now) > _ts(d)

    def state(self, now, due=None) -> str:
        """'draft', 'scheduled' (before opens), 'open', 'late' (past due, before any close) or 'closed'."""
        if self.draft:
            return "draft"
        if not self.is_open(now):
            return "scheduled"
        if self.is_closed(now, due):
            return "closed"
        return "late" if self.is_late(now, due) else "open"

    @field_validator("set", mode="before")
    @classmethod
    def _flatten(cls, v):
        return flatten(v) if isinstance(v, dict) else v

    @model_validator(mode="after")
    def _unique(self):
        ids = [s.id for s in self.steps]
        if len(set(ids)) != len(ids):
            raise Refusal("step ids must be unique", "os ids das etapas devem ser únicos")
        if "intro" in ids:
            raise Refusal("'intro' is reserved for the opening text; choose another step id",
                          "'intro' é reservado para o texto de abertura; escolha outro id de etapa")
        order = [(s.id, q) for s in self.steps for q in s.questions]
        place = {f"{sid}/{q.id}": n for n, (sid, q) in enumerate(order)}
        for n, (sid, q) in enumerate(order):
            if q.predicts is None:
                continue
            target = q.predicts if "/" in q.predicts else f"{sid}/{q.predicts}"
            m = place.get(target)
            if m is None or m <= n or order[m][1].kind not in ("number", "measure", "choice"):
                raise Refusal(f"question '{sid}/{q.id}': predicts = '{q.predicts}' names no number, measure or"
                              " choice question after it in this worksheet",
                              f"pergunta '{sid}/{q.id}': predicts = '{q.predicts}' não é uma pergunta number,"
                              " measure ou choice depois dela neste roteiro")
        return self


def course_order(sheets) -> list[tuple[int, str, Any]]:
    """``(file name, header or None)`` pairs in the course's order, numbered from 1: by ``order``, then by file
    name (the ones without an ``order``, and files whose header does not read, after them). The number is the
    place among every worksheet of the folder, drafts and unopened ones too, so that "Roteiro 4" keeps its
    number all semester (a student may see 1, 2, 4 while 3 is a draft)."""
    def key(item):
        name, h = item
        o = getattr(h, "order", None)
        return (o is None, o or 0, name)
    return [(i + 1, name, h) for i, (name, h) in enumerate(sorted(sheets, key=key))]


def check_points_per_attempt(v: list[float] | None) -> list[float] | None:
    """``points_per_attempt``: one fraction or more, each in [0, 1], never rising (a later try worth more than an
    earlier one would reward a blind first guess)."""
    if v is None:
        return v
    if not 1 <= len(v) <= 100 or any(not 0 <= f <= 1 for f in v) or any(b > a for a, b in zip(v, v[1:])):
        got = ", ".join(f"{f:g}" for f in v[:12]) + (", ..." if len(v) > 12 else "")
        raise Refusal(f"the fractions of the points for a right answer at try 1, 2, ... (e.g. [1.0, 0.5, 0.25]):"
                      f" 1 to 100 values, each between 0 and 1, never rising (got [{got}])",
                      f"as frações dos pontos de uma resposta certa na tentativa 1, 2, ... (ex.: [1.0, 0.5, 0.25]):"
                      f" de 1 a 100 valores, cada um entre 0 e 1, sem crescer (recebido [{got}])")
    return v


def _ts(t) -> float:
    """Unix seconds of a time given as seconds or as an aware datetime."""
    return t.timestamp() if isinstance(t, datetime) else float(t)


def flatten(d: dict, prefix: str = "") -> dict:
    """``{"sampling": {"f0": 1}}`` and ``{"sampling.f0": 1}`` both give ``{"sampling.f0": 1}``."""
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


# ------------------------------------------------------------------------------------------
# splitting a file and finding lines
# ------------------------------------------------------------------------------------------
SECTION_RE = re.compile(r"^:::\s*([a-z0-9][a-z0-9_-]*)\s+(pt|en)\s*$")


class Parsed:
    """A split worksheet file: header dictionary, body sections and where everything is."""

    def __init__(self, path: str, header: dict, header_line0: int, key_lines: dict, sections: dict, section_lines: dict):
        self.path = path
        self.header = header
        self.header_line0 = header_line0  #: file line of the first front-matter line (1-based)
        self.key_lines = key_lines  #: path tuple -> line within the front matter (1-based)
        self.sections = sections  #: (step_id, lang) -> Markdown text
        self.section_lines = section_lines  #: (step_id, lang) -> file line of the marker

    def line_of(self, loc: tuple) -> int:
        """File line of a location ``("steps", 0, "questions", 1, "answer")`` (longest known prefix)."""
        loc = tuple(loc)
        while loc:
            if loc in self.key_lines:
                return self.header_line0 + self.key_lines[loc] - 1
            # a table written as dotted keys (hints.pt = ..., hints.en = ...): its first line
            inner = [n for k, n in self.key_lines.items() if k[:len(loc)] == loc]
            if inner:
                return self.header_line0 + min(inner) - 1
            loc = loc[:-1]
        return self.header_line0

    def where(self, loc: tuple) -> str:
        return f"{self.path}:{self.line_of(loc)}"

    def header_texts(self):
        """Every text of the front matter with its location: ``(("steps", 0, "title", "pt"), "...")``."""
        def walk(obj, loc):
            if isinstance(obj, dict):
                for k, v in obj.items():
                    yield from walk(v, loc + (k,))
            elif isinstance(obj, list):
                for j, v in enumerate(obj):
                    yield from walk(v, loc + (j,))
            elif isinstance(obj, str):
                yield loc, obj
        yield from walk(self.header, ())


def split_file(text: str, path: str) -> Parsed:
    lines = text.splitlines()
    if not lines or lines[0].strip() != "+++":
        raise LabError([f"{path}:1: a worksheet starts with a line '+++', then its TOML header, then '+++'"])
    try:
        end = next(i for i in range(1, len(lines)) if lines[i].strip() == "+++")
    except StopIteration:
        raise LabError([f"{path}:1: the header opened by '+++' on line 1 is never closed by a second '+++' line"]) from None
    head = "\n".join(lines[1:end])
    try:
        header = tomllib.loads(head)
    except RecursionError:  # 5000 nested '[' : tomllib recurses once per level
        raise LabError([f"{path}:2: o cabeçalho aninha listas ou tabelas fundo demais (use poucos níveis)"
                        if is_portuguese(head) else
                        f"{path}:2: the header nests lists or tables too deep (keep to a few levels)"]) from None
    except tomllib.TOMLDecodeError as exc:
        raise LabError([toml_problem(path, lines[1:end], exc, is_portuguese(head))]) from None
    key_lines = toml_key_lines(lines[1:end])
    sections: dict = {}
    section_lines: dict = {}
    cur = None
    buf: list[str] = []
    problems = []
    for n in range(end + 1, len(lines)):
        ln = lines[n]
        m = SECTION_RE.match(ln.strip())
        if m:
            if cur is not None:
                sections[cur] = "\n".join(buf).strip()
            cur = (m.group(1), m.group(2))
            if cur in section_lines:
                problems.append(f"{path}:{n + 1}: the text of '{cur[0]}' in '{cur[1]}' is given twice"
                                f" (first on line {section_lines[cur]})")
            section_lines[cur] = n + 1
            buf = []
        elif ln.strip() == ":::":
            continue  # an optional closing fence
        elif cur is None:
            if ln.strip():
                problems.append(f"{path}:{n + 1}: text before the first section marker; start it with a line"
                                " '::: intro pt' (or '::: <step-id> pt|en')")
        else:
            buf.append(ln)
    if cur is not None:
        sections[cur] = "\n".join(buf).strip()
    if problems:
        raise LabError(problems)
    return Parsed(path, header, 2, key_lines, sections, section_lines)


_KEY_RE = re.compile(r'^\s*((?:"[^"]*"|\'[^\']*\'|[A-Za-z0-9_-]+)(?:\s*\.\s*(?:"[^"]*"|\'[^\']*\'|[A-Za-z0-9_-]+))*)\s*=')
_PART_RE = re.compile(r'"([^"]*)"|\'([^\']*)\'|([A-Za-z0-9_-]+)')


def _key_parts(key: str) -> list[str]:
    return [a or b or c for a, b, c in _PART_RE.findall(key)]


def toml_key_lines(lines: list[str]) -> dict[tuple, int]:
    """Map each table and key of a TOML text to its line (1-based), arrays of tables by index.

    A light scan, enough to point an author at the line of a schema error: ``[[steps]]`` and
    ``[[steps.questions]]`` count their entries, ``key = value`` lines (dotted keys too) are recorded
    under the current table, multi-line strings and arrays are skipped.
    """
    out: dict[tuple, int] = {}
    counters: dict[tuple, int] = {}
    current: tuple = ()
    open_ml: str | None = None
    depth = 0  # open brackets of a multi-line array / inline table
    for n, raw in enumerate(lines, start=1):
        line = raw
        if open_ml is not None:
            if open_ml in line:
                open_ml = None
            continue
        if depth > 0:
            depth += line.count("[") + line.count("{") - line.count("]") - line.count("}")
            continue
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        if s.startswith("[["):
            parts = _key_parts(s[2:s.find("]]")])
            base: tuple = ()
            for j, p in enumerate(parts):
                base = base + (p,)
                if j < len(parts) - 1 and base in counters:
                    base = base + (counters[base],)
            counters[base] = counters.get(base, -1) + 1
            current = base + (counters[base],)
            out.setdefault(base, n)
            out[current] = n
            continue
        if s.startswith("["):
            parts = _key_parts(s[1:s.find("]")])
            base = ()
            for p in parts:
                base = base + (p,)
                if base in counters:
                    base = base + (counters[base],)
            current = base
            out[current] = n
            continue
        m = _KEY_RE.match(line)
        if not m:
            continue
        key = current + tuple(_key_parts(m.group(1)))
        out[key] = n
        rest = line[m.end():].strip()
        for delim in ('"""', "'''"):
            if rest.startswith(delim) and rest.count(delim) == 1:
                open_ml = delim
        if open_ml is None:
            # strip strings before counting brackets
            bare = re.sub(r'"(?:[^"\\]|\\.)*"|\'[^\']*\'', "", rest)
            depth = bare.count("[") + bare.count("{") - bare.count("]") - bare.count("}")
            if depth < 0:
                depth = 0
    return out


def validate_header(parsed: Parsed) -> Header:
    try:
        return Header.model_validate(parsed.header)
    except ValidationError as err:
        pt = is_portuguese(parsed.header)
        problems, seen = [], set()
        errs = err.errors()
        for e in errs:  # one line per mistake: a union's members fail at the same key
            loc = clean_loc(e["loc"])
            if e["type"] in ("string_type", "model_type", "dict_type") and any(
                    o is not e and o["type"] not in ("string_type", "model_type", "dict_type")
                    and clean_loc(o["loc"])[:len(loc)] == loc for o in errs):
                continue  # the other member's error says more (section = {pt, en} missing .en)
            if loc not in seen:
                seen.add(loc)
                problems.append(f"{parsed.where(loc)}: {schema_problem(parsed, e, pt, Header)}")
        raise LabError(problems) from None
