"""A student's control law (maglev/law.py) cannot break the class or reach the server: an attacker's replay.

The law is text a student types into the lab or posts to ``POST /api/simulate``; the server checks it
on Python's ``ast``, renames every name to ``v_NAME``, compiles it with numba and runs it inside the
cascade kernel at every sample, and evaluates its states' initial values with ``eval``. The promises
this file checks, one test each (4 and 7 have two):

1. Every escape is refused with one line naming line and column, in English and Portuguese, and
   load_config refuses it as a ConfigError: dunder names, attributes, calls of anything but the
   language's functions, lambdas, strings, ``:=``, ``*``, imports hidden after ``;`` on a ``state``
   line, a lone CR as a line break, NUL bytes, a BOM, homoglyphs and NFKC look-alikes of the inputs,
   huge literals, the exponent rule.
2. Text that stresses the parser (deep nesting, long chains, brackets, 5000-digit numbers) is
   refused, cleanly and within a second or two.
3. Tabs, CRLF, a lone CR, form feeds, line continuations, trailing blanks, comments that say
   ``state`` and full-width letters change nothing: the law is the one written plainly.
4. A student's names cannot collide with the generated code's (``inp``, ``S``, ``law``, ``_f_min``,
   ``v_x``, index arithmetic): the code reads ``inp`` and ``S`` at constant indices only and writes
   ``S`` only at the law's own states and the u/i_ref slots, however many states there are.
5. Whatever ``check`` accepts, ``compile_law`` compiles or refuses with a LawError (never a
   RecursionError from a long chain, never a numba TypingError from CPython's constant folding).
6. ``Law.initial_state`` returns one float per state, NaN for what has no value, and never raises
   or hangs (overflow, ``1 % 0``, the language's functions, ``(-1) ** 0.5`` which Python makes
   complex, long chains).
7. A non-finite value the law makes stops the run (status law_stopped, event law_not_finite) and
   never reaches the record: every recorded signal is finite, in output "v" (v, u, i_ref) and in
   output "u" (u, and the i_ref eq. 36 makes of it).
8. Compiling any law within the 10 kB limit takes at most ~5 s (measured in a child process,
   killed past the budget): a student cannot hold a compute slot or a live session for minutes.
9. The REST API answers a law that breaks the compiler or the initial values with a 422 naming line
   and column (or a run), never a 500.

Tests marked ``# FAILS TODAY`` replay an attack that works at the time of writing; they assert the
behaviour the promise asks for.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

import maglev
from maglev.config import ConfigError
from maglev.engine import make_model
from maglev.law import LawError, check, compile_law, python_source

ROOT = Path(__file__).resolve().parents[1]
COMPILE_BUDGET = 5.0  #: seconds a law of <= 10 kB may take to compile (after numba is warm)


def _layout():
    """The cascade kernel's layout of S as the law sees it: where its states start, the u/i_ref slots."""
    from maglev.engine.kernels.cascade import NS, S_IREF, S_U

    return NS, (("u", S_U), ("i_ref", S_IREF))


def _params() -> dict[str, float]:
    return make_model(maglev.load_config("pabst-pd")).law_parameters()


def _fill(first: str, line: str, limit: int = 9_990) -> str:
    """``first`` then as many copies of ``line`` as fit in ``limit`` characters."""
    n = (limit - len(first)) // len(line)
    return first + line * n


def _names(n: int) -> list[str]:
    """``n`` distinct short names that are not keywords, inputs, outputs or functions."""
    import itertools
    import keyword
    import string

    taken = set(keyword.kwlist) | set(keyword.softkwlist) | set(maglev.law.INPUTS) | set(maglev.law.FUNCTIONS) \
        | {"v", "u", "i_ref", "state"}
    pool = ("".join(p) for size in (1, 2, 3) for p in itertools.product(string.ascii_letters, repeat=size))
    return list(itertools.islice((w for w in pool if w not in taken), n))


def _many_states_one_line() -> str:
    """About 2000 states declared on one ``state`` line with ``;`` (the most states 10 kB can hold)."""
    names = _names(2100)
    n = len(names)
    while len("state " + ";".join(f"{a}=0" for a in names[:n]) + "\nv=x\n") > 10_000:
        n -= 1
    return "state " + ";".join(f"{a}=0" for a in names[:n]) + "\nv=x\n"


def _short(value) -> str:
    """A readable test id: the law's text, abbreviated."""
    text = ascii(value)[1:-1] if isinstance(value, str) else str(value)
    return text if len(text) <= 40 else f"{text[:30]}...({len(value)} chars)"


def _assert_refused(law: str, where: str, what: str, output: str = "v") -> None:
    with pytest.raises(LawError) as err:
        check(law, output)
    (line,), (line_pt,) = err.value.problems, err.value.problems_pt
    assert line.startswith(f"law.source: {where}") and what in line, line
    assert line_pt.startswith("law.source: linha ") and "coluna" in line_pt, line_pt
    with pytest.raises(ConfigError) as cerr:  # and nowhere does it reach the engine
        maglev.load_config("pabst-pd", overrides={"law.source": law, "law.output": output})
    assert cerr.value.problems == err.value.problems


def _assert_stopped_clean(run) -> None:
    """The run stopped on the law's non-finite value, and no non-finite sample reached the record."""
    kinds = [e["kind"] for e in run.events]
    assert run.status == "law_stopped" and run.metrics["diverged"], (run.status, kinds)
    assert "law_not_finite" in kinds and kinds[-1] == "diverged", kinds
    _assert_finite(run)


def _assert_finite(run) -> None:
    bad = {k: int(np.sum(~np.isfinite(s))) for k, s in run.signals.items() if not np.all(np.isfinite(s))}
    assert not bad, f"non-finite samples recorded: {bad}"


# ---- 1. escapes ----------------------------------------------------------------------------------
@pytest.mark.parametrize("law, where, what", [
    # Python objects: dunders, attributes, builtins, calls of anything else
    ("v = __builtins__", "line 1, column 5", "'__builtins__' is not defined"),
    ("__class__ = 1\nv = 1", "line 1, column 1", "may not start with '_'"),
    ("_f_min = 1\nv = 1", "line 1, column 1", "may not start with '_'"),
    ("v = x.__class__.__mro__", "line 1, column 5", "attribute access"),
    ("v = getattr(x, 'real')", "line 1, column 5", "'getattr' cannot be called"),
    ("v = eval(x)", "line 1, column 5", "'eval' cannot be called"),
    ("v = min(x, i)(x)", "line 1, column 5", "cannot be called"),
    ("v = (lambda a=__import__('os'): 1)()", "line 1, column 5", "cannot be called"),
    ("v = min(*x, *i)", "line 1, column 13", "* is not part"),
    ("v = min(x, **i)", "line 1, column 5", "takes no named arguments"),
    ("v = (a := x)", "line 1, column 6", "the := operator"),
    ("v = b'x'", "line 1, column 5", "bytes is not a number"),
    ("v = f'{x}'", "line 1, column 5", "a string"),
    ("v = None", "line 1, column 5", "NoneType is not a number"),
    ("v = ...", "line 1, column 5", "ellipsis is not a number"),
    ("min = 1\nv = 1", "line 1, column 1", "is a function of the language"),
    ("v = min", "line 1, column 5", "is a function: call it"),
    ("class A: pass\nv = 1", "line 1, column 1", "a class is not part"),
    ("match x:\n    case 1:\n        v = 1", "line 1, column 1", "is not part"),
    ("if x: v = 1", "line 1, column 1", "an if block"),
    ("v = 2\nv **= 99999", "line 2, column 1", "only += -= *= /="),
    # the state keyword: what follows ; on its line is a state too, a comment is a comment
    ("state a = 0; import os\nv = 1", "line 1, column 14", "a state line declares one state"),
    ("state a = 0; v = x", "line 1, column 14", "a state line declares one state"),
    ("state a = 0; b = r\nv = a", "line 1, column 14", "a state line declares one state"),
    ("state a = 0; x = 1\nv = a", "line 1, column 14", "a state line declares one state"),
    ("v = (x +\n  state + 1)", "line 2, column", "a state line declares one state"),  # 'state' began a continuation line
    (_many_states_one_line(), "line 1, column", "more than 200 statements"),
    ("".join(f"state s{k} = 0\n" for k in range(33)) + "v = x", "line 33, column 7", "more than 32 states"),
    ("v = x" + " + x" * 151, "line 1, column 1", "more than 150 chained operations"),
    ("state a = g" + " + g" * 2_000 + "\nv = a + x", "line 1, column 7", "more than 150 chained operations"),
    ("v = x" + "<x" * 82, "line 1, column 1", "more than 80 branching operations"),
    ("# state a = 0\nv = a", "line 2, column 5", "'a' is not defined"),
    ("state state = 1\nv = 1", "line 1, column 7", "'state' is a function of the language"),
    ("v = 1; import os", "line 1, column 8", "import is not part"),
    ("state a = 0\rimport os\nv = a", "line 2, column 1", "import is not part"),  # a lone CR ends a line
    # bytes that are not text
    ("v = 1\x00", "line 1, column 1", "null bytes"),
    ("v = 1  # \x00", "line 1, column 1", "null bytes"),
    ("\ufeffv = 1", "line 1, column 1", "U+FEFF"),
    ("v = 1\x0b", "line 1, column 6", "U+000B"),
    # homoglyphs: NFKC look-alikes are the inputs themselves, other scripts other names
    ("\uff3f\uff3fimport\uff3f\uff3f = 1\nv = 1", "line 1, column 1", "invalid character"),  # full-width __
    ("\uff58 = 1\nv = x", "line 1, column 1", "'x' is an input"),  # full-width x
    ("\U0001d431 = 1\nv = 1", "line 1, column 1", "'x' is an input"),  # mathematical bold x
    ("v = \u0445", "line 1, column 5", "'\u0445' is not defined"),  # Cyrillic ha, not an input
    # numbers and the exponent rule
    ("v = 9.0 ** 9.0 ** 9.0", "line 1, column 12", "the exponent of ** must be a number"),
    ("v = x ** --101", "line 1, column 10", "the exponent of ** must be a number"),
    ("v = x ** 1e308", "line 1, column 10", "|p| <= 100"),
    ("state a = g ** (1 / 3)\nv = a", "line 1, column 17", "the exponent of ** must be a number"),
    ("v = 0x" + "f" * 9000, "line 1, column 5", "beyond the float range"),
    ("v = 1" + "0" * 400 + ".0", "line 1, column 5", "beyond the float range"),
], ids=_short)
def test_every_escape_is_refused_naming_line_and_column(law, where, what):
    _assert_refused(law, where, what)


# ---- 2. parser stress ----------------------------------------------------------------------------
@pytest.mark.parametrize("law, where, what", [
    ("v = x" + "*x" * 4_900, "line 1, column 1", "nested more than 50"),  # Python's parser gives up
    ("v = " + "not " * 2_400 + "x", "line 1, column 1", "nested more than 50"),
    ("v = " + "-" * 9_000 + "x", "line 1, column 1", "nested more than 50"),
    ("v = x" + "**1" * 3_000, "line 1, column 1", "nested more than 50"),
    ("v = " + "abs(" * 51 + "x" + ")" * 51, "line 1, column 1", "nested more than 50"),
    ("v = " + "x if x else " * 60 + "x", "line 1, column 1", "nested more than 50"),
    ("v = " + "(" * 201 + "x" + ")" * 201, "line 1, column 205", "too many nested parentheses"),
    ("v = " + "[" * 3_000 + "]" * 3_000, "line 1, column 205", "too many nested parentheses"),
    ("v = " + "9" * 5_000, "line 1, column 1", "Exceeds the limit (4300 digits)"),
], ids=_short)
def test_text_that_stresses_the_parser_is_refused_quickly(law, where, what):
    t0 = time.perf_counter()
    with pytest.raises(LawError) as err:
        check(law, "v")
    assert time.perf_counter() - t0 < 2.0
    (line,) = err.value.problems
    assert line.startswith(f"law.source: {where}") and what in line, line


# ---- 3. white space and look-alikes change nothing -----------------------------------------------
PLAIN = "state a = 0\nv = a + x\na = x\n"


@pytest.mark.parametrize("variant", [
    "state\ta = 0\nv = a + x\na = x\n",
    "state a = 0\r\nv = a + x\r\na = x\r\n",
    "state a = 0\rv = a + x\ra = x\r",
    "\fstate a = 0\nv = a + x\n\fa = x\n",
    "  state a = 0\nv = a + x\na = x\n",
    "state a = 0\nv = a + \\\n    x\na = x\n",
    "state a = 0  # state b = 1; import os\nv = a + x  # __import__('os')\na = x\n",
    "state a = 0\nv = a + x\na = x" + " " * 9_000 + "\n",
    "state a = 0\n\uff56 = a + \uff58\na = \uff58\n",  # full-width v and x: NFKC makes them v and x
], ids=["tab", "crlf", "cr", "form-feed", "indented-state", "continuation", "comments", "trailing-blanks",
        "full-width"])
def test_white_space_and_look_alikes_change_nothing(variant):
    NS, slots = _layout()
    law, plain = check(variant, "v"), check(PLAIN, "v")
    assert law.states == plain.states == ("a",)
    assert python_source(law, NS, dict(slots)) == python_source(plain, NS, dict(slots))


# ---- 4. the generated code's own names and S -----------------------------------------------------
def _subscripts(code: str) -> tuple[set, set, set]:
    """The generated code's names, and the constant indices it reads and writes ``S`` at."""
    import ast

    tree = ast.parse(code)
    names, reads, writes = set(), set(), set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            names.add(node.id)
        if isinstance(node, ast.Subscript):
            assert isinstance(node.value, ast.Name) and node.value.id in ("inp", "S"), ast.unparse(node)
            assert isinstance(node.slice, ast.Constant) and isinstance(node.slice.value, int), ast.unparse(node)
            if node.value.id == "S":
                (writes if isinstance(node.ctx, ast.Store) else reads).add(node.slice.value)
            else:
                assert 0 <= node.slice.value < len(maglev.law.INPUTS)
    return names, reads, writes


COLLIDING = """state inp = 0
state S = 1
state law = 2
state NS = 3
state j = 4
state state_base = 5
f_min = inp + S + x
v_x = x
inp = inp + 1
S = v_x
NS = NS + j
state_base = state_base * 2
law = 7
j = j - 1
u = law + NS
i_ref = f_min
\u0445 = 1000
v = v_x + \u0445 * 0
"""


def test_a_students_names_cannot_reach_the_generated_codes_own_or_write_outside_its_states():
    NS, slots = _layout()
    compiled = compile_law(COLLIDING, "v", NS, slots)
    n = len(compiled.law.states)
    names, reads, writes = _subscripts(compiled.code)
    assert {nm for nm in names if not nm.startswith("v_")} == {"inp", "S"}  # and `law`, the def, is not a Name
    allowed = set(range(NS, NS + n)) | {index for _, index in slots}
    assert reads <= set(range(NS, NS + n)) and writes == allowed
    # run it on an S with sentinels around: only the states and the u/i_ref slots change
    S = np.full(NS + n + 16, 12345.0)
    S[NS:NS + n] = compiled.law.initial_state(_params())
    before = S.copy()
    inp = np.array([0.005, 0.2, 0.005, 0.0] + [_params()[k] for k in maglev.law.INPUTS[4:]])
    y = compiled.fn(inp, S)
    assert y == pytest.approx(0.005)
    changed = set(np.flatnonzero(S != before))
    assert changed <= allowed and S[NS + n:].tolist() == [12345.0] * 16
    assert S[NS:NS + n].tolist() == [1.0, 0.005, 7.0, 7.0, 3.0, 10.0]  # inp, S, law, NS, j, state_base
    assert S[dict(slots)["u"]] == 14.0 and S[dict(slots)["i_ref"]] == pytest.approx(1.005)
    run = maglev.simulate("pabst-pd", law=COLLIDING, duration=0.05)
    _assert_finite(run)


def test_the_most_states_a_law_may_have_write_only_their_own_slots():
    NS, slots = _layout()
    law = check("".join(f"state s{k} = {k}\n" for k in range(maglev.law.MAX_STATES)) + "v = x\n", "v")
    assert len(law.states) == maglev.law.MAX_STATES
    _, reads, writes = _subscripts(python_source(law, NS, dict(slots)))
    assert reads == writes == set(range(NS, NS + len(law.states)))
    assert len(law.initial_state(_params())) == len(law.states)


# ---- 5. what check accepts, compile_law compiles -------------------------------------------------
@pytest.mark.parametrize("law", [
    pytest.param("v = x" + " + x" * 200, id="chain-200"),
    pytest.param("v = abs((-1) ** 0.5) + x", id="abs-of-complex-constant"),
    # FAILS TODAY: a left-nested chain is one level for the depth rule, but ast.unparse in
    # python_source recurses once per term: RecursionError past ~330 terms (1.3 kB of text)
    pytest.param("v = x" + " + x" * 500, id="chain-500"),
    # FAILS TODAY: CPython's compile() folds (-1.0) ** 0.5 into a complex constant and numba refuses
    # to return or store a complex: numba TypingError instead of NaN or a LawError
    pytest.param("v = (-1) ** 0.5 + x", id="folded-complex-returned"),
    pytest.param("v = x - (0 - 2.5) ** 1.5", id="folded-complex-arithmetic"),
    pytest.param("state s = 0\ns = (-1) ** 0.5\nv = x + 0 * s", id="folded-complex-stored"),
    pytest.param("v = x if (-1) ** 0.5 < x else 0", id="folded-complex-compared"),
])
def test_whatever_check_accepts_compiles_or_is_a_law_error(law):
    NS, slots = _layout()
    try:
        check(law, "v")
    except LawError:  # refused before the compiler (a chain past MAX_CHAIN)
        return
    try:
        compiled = compile_law(law, "v", NS, slots)
    except LawError as err:
        assert err.problems[0].startswith("law.source: line "), err.problems
        return
    S = np.zeros(NS + len(compiled.law.states))
    y = compiled.fn(np.array([0.005, 0.2, 0.005, 0.0] + [_params()[k] for k in maglev.law.INPUTS[4:]]), S)
    assert isinstance(y, float)


# ---- 6. initial values ---------------------------------------------------------------------------
@pytest.mark.parametrize("init, finite", [
    ("((9.0 ** 100) ** 100) ** 100", False),  # OverflowError: NaN
    ("(1e-300 ** 100) ** -100", False),  # 0.0 ** -100: ZeroDivisionError, NaN
    ("T0 ** -100", False),
    ("1 % 0", False),
    ("0 ** -1", False),
    ("1e308 * 10 - 1e308 * 10", False),
    ("-(2 < 1) + (1 < 2) * g", True),
    # FAILS TODAY: every function call in an initial value raises TypeError('required field "lineno"
    # missing from expr'): _Rename.visit_Call makes a Name without a location, and initial_state
    # compiles the tree itself (python_source unparses it, so the kernel's code is fine);
    # maglev.simulate("pabst-pd", law="state a = sqrt(g)\nv = 0 * a + x") raises it
    ("sqrt(g)", True),
    ("min(" + ", ".join(["g"] * 16) + ")", True),
    ("clip(1e308 * 10, 0, 1)", True),
    ("exp(1000)", False),
    ("log(0)", False),
    ("sqrt(-1)", False),
    ("sin(1e308 * 10)", False),
    ("abs((-1) ** 0.5)", False),  # NaN, as the kernel computes it (CPython used to fold it into a complex 1.0)
    # FAILS TODAY: a negative number to a fractional power is complex in Python; float() and < then
    # raise TypeError, which initial_state does not catch (the kernel would compute NaN)
    ("(-1) ** 0.5", False),
    ("(-g) ** 0.5", False),
    ("(0 - 1) ** 0.5 < 1", None),
    ("sqrt((-8) ** 0.5)", None),
    ("min((-1) ** 0.5, 1)", None),
    ("g" + " + g" * 140, True),  # the longest chains the checker lets through (2000 terms: refused, above)
], ids=_short)
def test_initial_values_are_floats_and_never_raise(init, finite):
    law = check(f"state a = {init}\nv = a + x", "v")
    t0 = time.perf_counter()
    values = law.initial_state(_params())
    assert time.perf_counter() - t0 < 1.0
    assert len(values) == 1 and isinstance(values[0], float)
    if finite is not None:
        assert math.isfinite(values[0]) == finite, values


# ---- 7. non-finite values stop the run before the record -----------------------------------------
@pytest.mark.parametrize("law", [
    "v = -1 / (x - x)",
    "v = sqrt(-1 - x)",
    "v = 1e308 * 10 + x",
    "u = 1 / (x - x)\nv = 0",
    "u = -exp(1000 + x)\nv = 0",
    "i_ref = sqrt(-1 - x)\nv = 0",
    "i_ref = log(x - x)\nv = 0",
    "state a = ((9.0 ** 100) ** 100) ** 100\nv = a + x",
    "state a = 1 % 0\nv = x\na = a + 1\nu = a",
    "state a = 0\na = a + 1\ni_ref = 1 if a < 30 else 0 / 0\nv = 0",
    "u = 1 / (x - x)",
    "u = -1 / (x - x)",
    "u = sqrt(-1 - x)",
], ids=_short)
def test_a_non_finite_value_stops_the_run_before_the_record(law):
    run = maglev.simulate("pabst-pd", law=law, duration=0.05)
    _assert_stopped_clean(run)


def test_an_outer_law_cannot_make_eq_36_record_an_infinite_current():
    # FAILS TODAY: with law.output = "u" the kernel checks u (finite: -1e307) and computes i_ref =
    # x sqrt(-m u / k) after the check: m/k = 686 makes it inf, and i_ref and e_i record inf before
    # the next sample's check stops the run (maglev.simulate("pabst-pd", law="u = -1e307"))
    run = maglev.simulate("pabst-pd", law="u = -1e307", duration=0.05)
    assert run.config.law.output == "u"
    _assert_finite(run)


# ---- 8. compile time -----------------------------------------------------------------------------
_CHILD = r"""
import json, sys, time
from maglev.engine.kernels.cascade import NS, S_IREF, S_U
from maglev.law import LawError, compile_law
slots = (("u", S_U), ("i_ref", S_IREF))
source, output = json.loads(sys.stdin.readline())
compile_law("v = x", "v", NS, slots)  # numba is warm: what follows is this law's own time
print("ready", flush=True)
t0 = time.perf_counter()
try:
    compile_law(source, output, NS, slots)
    outcome = "compiled"
except LawError:
    outcome = "refused"
print(json.dumps({"outcome": outcome, "seconds": time.perf_counter() - t0}), flush=True)
"""


def _compile_seconds(source: str, output: str = "v") -> dict:
    """Compile ``source`` in a child process, killed once it is past the budget."""
    # a law folder of its own: numba's cache would otherwise hold the law from an earlier run, and the
    # time measured would be a load, not a compile
    env = dict(os.environ, MAGLEV_LAW_DIR=tempfile.mkdtemp(prefix="maglev-law-compile-"))
    proc = subprocess.Popen([sys.executable, "-c", _CHILD], cwd=ROOT, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=lambda: os.nice(5), env=env)
    try:
        proc.stdin.write(json.dumps([source, output]) + "\n")
        proc.stdin.flush()
        ready = proc.stdout.readline()  # imports and warm-up: not counted
        assert ready.strip() == "ready", proc.stderr.read()[-2000:]
        t0 = time.monotonic()
        try:
            out, err = proc.communicate(timeout=COMPILE_BUDGET + 2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return {"outcome": "killed", "seconds": time.monotonic() - t0}
        assert proc.returncode == 0, err[-2000:]
        return json.loads(out.strip().splitlines()[-1])
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.slow
@pytest.mark.parametrize("law", [
    pytest.param(_fill("", "a=x;") + "\nv=a\n", id="2500-statements"),
    pytest.param(";".join(f"{a}=x" for a in _names(1_900)) + "\nv=x\n", id="1900-names"),
    pytest.param("v = x" + " + x" * 250, id="250-term-chain"),
    # the worst laws within the bounds of maglev/law.py (measured 1.0-2.8 s on this machine, numba warm)
    pytest.param("a = x\n" + "a = a + x\n" * 198 + "v = a\n", id="200-statements"),
    pytest.param("a = x\n" + "a = a * 0.99 + sqrt(abs(a))\n" * 198 + "v = a\n", id="200-statements-functions"),
    pytest.param("v = 0\n" + "".join(f"v = v + (x if x < {k} else r)\n" for k in range(80)), id="80-ternaries"),
    pytest.param("v = 0\n" + "v = v + sign(x)\n" * 40 + "v = v + clip(x, -1, 1)\n" * 20, id="40-sign-20-clip"),
    pytest.param("".join(f"state s{k} = 0\n" for k in range(32))
                 + "".join(f"s{k} = s{k} * 0.5 + x * {k} + s{(k + 1) % 32}\n" for k in range(32)) * 5 + "v = s0\n",
                 id="32-states-160-updates"),
    # FAILS TODAY (all below): numba's compile time grows faster than linearly in the branches and
    # the states, and nothing bounds either within the 10 kB limit. Measured on this 2-core machine,
    # numba warm: the 4900-link comparison chain > 600 s (killed), 2000 states on one line 253 s,
    # 912 state lines 60 s, 560 ternaries 48 s, 1900-term `or` 23 s, 800 clip calls 24 s, 1230 sign
    # calls > 120 s (killed)
    pytest.param("v = x" + "<x" * 4_900 + "\n", id="comparison-chain-4900"),
    pytest.param(_many_states_one_line(), id="2000-states-one-line"),
    pytest.param("".join(f"state {a}=0\n" for a in _names(900)) + "v=x\n", id="900-state-lines"),
    pytest.param("v = x" + " or x" * 1_900 + "\n", id="or-chain-1900"),
    pytest.param(_fill("v = 0\n", "v = v + " + "+".join(["(x if x<i else r)"] * 20) + "\n"), id="560-ternaries"),
    pytest.param(_fill("v = 0\n", "v = v + " + "+".join(["sign(x)"] * 30) + "\n"), id="1230-sign-calls"),
])
def test_any_law_within_the_size_limit_compiles_within_a_few_seconds(law):
    assert len(law) <= 10_000
    got = _compile_seconds(law)
    assert got["outcome"] in ("compiled", "refused") and got["seconds"] <= COMPILE_BUDGET, got


# ---- 9. REST -------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def client():
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    with TestClient(create_app(Settings(), live_lab=False), raise_server_exceptions=False) as c:
        yield c


@pytest.mark.parametrize("law, where", [
    ("v = x.__class__", "line 1, column 5"),
    ("state a = 0; import os\nv = a", "line 1, column 14"),
    ("v = 1\x00", "line 1, column 1"),
    # FAILS TODAY (500 Internal Server Error): RecursionError, numba TypingError, TypeError
    ("v = x" + " + x" * 1_000, None),
    ("v = (-1) ** 0.5 + x", None),
    ("state a = (-1) ** 0.5\nv = a + x", None),
], ids=["attribute", "state-semicolon-import", "nul", "chain-1000", "folded-complex", "complex-initial-value"])
def test_the_rest_api_answers_a_hostile_law_with_a_422_or_a_run_never_a_500(client, law, where):
    r = client.post("/api/simulate", json={"preset": "pabst-pd", "duration": 0.05, "signals": ["t", "x", "i_ref"],
                                           "overrides": {"law.source": law}})
    assert r.status_code in (200, 422), (r.status_code, r.text[:300])
    if r.status_code == 422:
        (problem,) = r.json()["problems"]
        assert problem.startswith("law.source: line ") and ", column " in problem, problem
        if where is not None:
            assert problem.startswith(f"law.source: {where}"), problem
    else:
        assert where is None, "a refused law ran"
        doc = r.json()
        assert doc["status"] in ("law_stopped", "tracking", "off_reference", "saturated", "on_coil", "fell", "diverged")
        assert all(v is not None for s in doc["signals"].values() for v in s)  # null is how JSON says non-finite
