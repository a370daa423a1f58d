"""The control-law language: the difference equation a student writes, checked, then compiled to native code.

A law is what would run on the controller's processor once every sampling period ``T0``. It is a
small subset of Python's syntax, one statement a line::

    # inner PID, Discretization 2 (eqs. 42-45): the velocity form
    state e1 = 0          # states keep their value from one sample to the next
    state e2 = 0
    state v1 = 0
    q0 = Kp * (1 + T0 / (2 * Ti) + Td / T0)
    ...
    e = r - i
    v = v1 + q0 * e + q1 * e1 + q2 * e2
    v1 = clip(v, -v_max, v_max)
    e2 = e1
    e1 = e

The language
------------
- ``state NAME = EXPR`` declares a state and its value at the start of the run (EXPR of numbers and
  parameters). State declarations come first; a state is read and assigned like any name, and what
  it holds at the end of a sample is what it holds at the start of the next.
- ``NAME = EXPR`` and ``NAME += EXPR`` (``-= *= /=``) assign; a name is read only after it was
  assigned (or is an input or a state).
- Expressions: numbers, ``+ - * / % **`` (the exponent a number, ``|p| <= 100``), comparisons,
  ``and or not``, ``a if c else b``, and the functions ``min max abs sqrt exp log sin cos tanh clip
  sign`` (``clip(a, lo, hi)``). True is 1 and False is 0.
- Nothing else: no attribute access, other calls, imports, loops, ``if`` blocks, functions,
  lambdas, comprehensions, strings or subscripts. A source is at most 10 kB and nests at most 50
  levels. Each refusal names the line and column, in English and in Portuguese.

Inputs and outputs
------------------
Each sample the law reads ``x`` [m] and ``i`` [A] as sampled (after the analog filters the
configuration has on, with the sensor noise), the reference ``r`` (after its prefilter: m, or A for
the current loop alone), the time ``t`` [s] and ``T0`` [s], and parameters of the plant as the
controller knows them (:data:`PARAMETERS`). With ``output = "v"`` it sets the coil voltage ``v`` [V]
(saturated to ``+-v_max`` after the law, held until the next sample) and may set ``u`` and
``i_ref`` to have them recorded (with the current loop alone ``i_ref`` is the reference ``r`` unless
the law sets it); with ``output = "u"`` it sets only the magnetic acceleration ``u``
[m/s^2] of the outer loop, and the thesis's feedback linearization (eq. 36) and the configured inner
PID do the rest. Division by zero gives an infinity, a square root of a negative number NaN: a
non-finite output stops the run, as a diverging plant does, and says so.

How it runs
-----------
:func:`check` parses the text with :mod:`ast` and refuses anything outside the list above;
:func:`compile_law` turns the checked tree into Python source (every name renamed, so nothing of
the host can be reached) and has it compiled once with numba, in a compiler process bounded in time
and memory (:mod:`maglev.lawbuild`), to a function the cascade kernel calls at every sampling
instant. The text itself is never evaluated.
"""

from __future__ import annotations

import ast
import copy
import math
import re
import threading
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from maglev.errors import LawError  # its home is maglev.errors (lawbuild raises it too); users import it from here

MAX_SOURCE = 10_000  #: characters of a law's source
MAX_DEPTH = 50  #: nesting of a law's syntax tree, as the student sees it (a + b + c is one level)
MAX_EXPONENT = 100.0  #: the largest |p| of ``a ** p``
# Bounds on what numba must compile. Its time grows faster than linearly in branches and states: an
# attack run found, within 10 kB, a 4900-link comparison chain compiling for over 10 min, 912 states
# 60 s, 560 ternaries 48 s, 1230 sign() calls over 2 min. Within these bounds the worst found
# (32 states updated 160 times; 200 statements of functions) compiles in 2.8 s on 2 cores running at
# half their usual speed (tests/test_security_law.py measures each in a child process, budget 5 s).
MAX_STATES = 32  #: states of one law
MAX_STATEMENTS = 200  #: statements of one law
MAX_CHAIN = 150  #: operations chained in one expression (a + b + ... : each ``+`` one)
# CPython 3.11 keeps one recursion counter for building and reading syntax trees (``ast.parse``,
# ``compile`` of a tree) per interpreter, not per thread: two labs checking laws at once could leave it
# off and the next parse raised "SystemError: AST constructor recursion depth mismatch" (CPython
# gh-106905; seen in CI with two laws applied together, reproduced in tests/test_law.py). One lock
# around every such call: a law is parsed in milliseconds.
_AST_LOCK = threading.Lock()
MAX_BRANCHES = 80  #: branching operations of one law: ``a if c else b``, and/or, chained comparisons,
#: ``%``, and the branching functions min, max, clip, sign

#: read every sample, in the order of the kernel's input vector
SIGNALS = ("x", "i", "r", "t", "T0")
#: constant within a run: the plant as the controller's model knows it
PARAMETERS = {
    "m": "sphere mass the controller assumes (compensator.mass, else plant.mass) [kg]",
    "k": "magnetic force constant the controller assumes (compensator.k, else plant.k) [N m^2/A^2]",
    "g": "gravitational acceleration [m/s^2]",
    "R": "coil resistance [ohm]",
    "L1": "coil inductance with the sphere removed [H]",
    "D": "sphere diameter [m]",
    "f_e": "buoyancy force [N]",
    "x_min": "closest position, the coil face (D/2) [m]",
    "v_max": "voltage limit [V]",
}
INPUTS = SIGNALS + tuple(PARAMETERS)
OUTPUTS = {"v": ("v", "u", "i_ref"), "u": ("u",)}  #: names a law may set, by output mode

FUNCTIONS = {  # name -> (lowest, highest) number of arguments
    "min": (2, 16), "max": (2, 16), "abs": (1, 1), "sqrt": (1, 1), "exp": (1, 1), "log": (1, 1),
    "sin": (1, 1), "cos": (1, 1), "tanh": (1, 1), "clip": (3, 3), "sign": (1, 1),
}

_STATE = re.compile(r"^(\s*)state(\s+)")


def _where(line: int, col: int) -> tuple[str, str]:
    return f"line {line}, column {col + 1}", f"linha {line}, coluna {col + 1}"


class _Refused(Exception):
    def __init__(self, node_or_pos, en: str, pt: str):
        if isinstance(node_or_pos, tuple):
            self.line, self.col = node_or_pos
        else:
            self.line, self.col = getattr(node_or_pos, "lineno", 1), getattr(node_or_pos, "col_offset", 0)
        self.en, self.pt = en, pt


# what a refused construct is called, by its ast class: (English, Portuguese)
_NAMES = {
    ast.Attribute: ("attribute access (a.b)", "acesso a atributo (a.b)"),
    ast.Import: ("import", "import"), ast.ImportFrom: ("import", "import"),
    ast.For: ("a loop (for)", "um laço (for)"), ast.AsyncFor: ("a loop (for)", "um laço (for)"),
    ast.While: ("a loop (while)", "um laço (while)"),
    ast.Lambda: ("lambda", "lambda"),
    ast.ListComp: ("a comprehension", "uma compreensão de lista"),
    ast.SetComp: ("a comprehension", "uma compreensão de lista"),
    ast.DictComp: ("a comprehension", "uma compreensão de lista"),
    ast.GeneratorExp: ("a comprehension", "uma compreensão de lista"),
    ast.Subscript: ("a subscript (a[...])", "um índice (a[...])"),
    ast.JoinedStr: ("a string", "um texto (string)"),
    ast.If: ("an if block (write a if c else b)", "um bloco if (escreva a if c else b)"),
    ast.FunctionDef: ("a function definition", "uma definição de função"),
    ast.AsyncFunctionDef: ("a function definition", "uma definição de função"),
    ast.ClassDef: ("a class", "uma classe"),
    ast.Return: ("return (set v instead)", "return (atribua v)"),
    ast.With: ("with", "with"), ast.Try: ("try", "try"), ast.Raise: ("raise", "raise"),
    ast.Global: ("global", "global"), ast.Nonlocal: ("nonlocal", "nonlocal"), ast.Delete: ("del", "del"),
    ast.Assert: ("assert", "assert"), ast.NamedExpr: ("the := operator", "o operador :="),
    ast.List: ("a list", "uma lista"), ast.Tuple: ("a tuple (a comma: the decimal mark is a point, 1.5)",
                                                              "uma tupla (uma vírgula: o decimal é com ponto, 1.5)"), ast.Dict: ("a dict", "um dicionário"),
    ast.Set: ("a set", "um conjunto"), ast.Starred: ("*", "*"), ast.Await: ("await", "await"),
    ast.Yield: ("yield", "yield"), ast.YieldFrom: ("yield", "yield"),
    ast.Pass: ("pass", "pass"), ast.Break: ("break", "break"), ast.Continue: ("continue", "continue"),
}
_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Mod: "%", ast.Pow: "**"}
_AUG = (ast.Add, ast.Sub, ast.Mult, ast.Div)
_CMPS = (ast.Eq, ast.NotEq, ast.Lt, ast.LtE, ast.Gt, ast.GtE)


@dataclass(frozen=True)
class Law:
    """A checked law: the states with their initial expressions, and the tree of its statements."""

    source: str
    output: str  #: "v" or "u"
    states: tuple[str, ...]
    state_init: tuple[ast.expr, ...]
    body: tuple[ast.stmt, ...]
    sets: frozenset  #: the output names it assigns

    def initial_state(self, params: dict[str, float]) -> list[float]:
        """The states' values at the start of a run, from the declared expressions and ``params``."""
        values = []
        env = {f"v_{k}": float(v) for k, v in params.items()}
        env.update(_HELPERS_PY)
        for expr in self.state_init:
            tree = ast.fix_missing_locations(ast.Expression(_Rename().visit(_copy(expr))))
            with _AST_LOCK:
                code = compile(tree, "<law state>", "eval")
            try:
                value = eval(code, {"__builtins__": {}}, env)  # the checked tree, every name renamed
                values.append(float(value) if isinstance(value, (int, float)) else math.nan)
            except (ArithmeticError, ValueError, TypeError):
                values.append(math.nan)
        return values


def _copy(node):
    return copy.deepcopy(node)


def _chain(tree: ast.AST) -> int:
    """The syntax tree's true depth: what Python's own recursion (ast.unparse, compile) must go through."""
    deepest, stack = 0, [(tree, 0)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((c, d + 1) for c in ast.iter_child_nodes(node))
    return deepest


def _branches(tree: ast.AST) -> int:
    n = 0
    for node in ast.walk(tree):
        if isinstance(node, ast.IfExp):
            n += 1
        elif isinstance(node, ast.BoolOp):
            n += len(node.values) - 1
        elif isinstance(node, ast.Compare):
            n += len(node.ops) - 1
        elif isinstance(node, ast.BinOp) and isinstance(node.op, ast.Mod):
            n += 1  # numba's float modulo branches on the signs (1600 of them compiled for 6.7 s)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("min", "max", "clip", "sign"):
            n += max(1, len(node.args) - 1)
    return n


def _depth(tree: ast.AST) -> int:
    """Nesting as the student sees it: a chain ``a + b - c + ...`` is one level however long (the
    left operand of an operator does not count), a bracket, call or unary sign one more."""
    deepest, stack = 0, [(tree, 0)]
    while stack:
        node, d = stack.pop()
        deepest = max(deepest, d)
        if isinstance(node, ast.BinOp):
            stack.extend(((node.left, d), (node.right, d + 1)))
        else:
            stack.extend((c, d + 1) for c in ast.iter_child_nodes(node))
    return deepest


def check(source: str, output: str = "v") -> Law:
    """Parse and check a law; raises :class:`LawError` (line and column, English and Portuguese)."""
    if output not in OUTPUTS:
        raise LawError([f"law.output: must be 'v' or 'u' (got {output!r})"],
                       [f"law.output: deve ser 'v' ou 'u' (recebido {output!r})"])
    if len(source) > MAX_SOURCE:
        raise LawError([f"law.source: {len(source)} characters; allowed: <= {MAX_SOURCE}"],
                       [f"law.source: {len(source)} caracteres; permitido: <= {MAX_SOURCE}"])
    try:
        return _check(source, output)
    except _Refused as r:
        en, pt = _where(r.line, r.col)
        raise LawError([f"law.source: {en}: {r.en}"], [f"law.source: {pt}: {r.pt}"]) from None


def overrides(source: str, output: str | None = None) -> dict:
    """The configuration overrides that put ``source`` in place of the digital controller (``output``:
    what it sets, by default found from the text by :func:`output_of`)."""
    return {"law.source": source, "law.output": output or output_of(source)}


def output_of(source: str) -> str:
    """The output a law sets: ``"v"``, or ``"u"`` for a law that sets u and not v (else the error of ``"v"``)."""
    try:
        check(source, "v")
        return "v"
    except LawError as err_v:
        try:
            check(source, "u")
            return "u"
        except LawError:
            raise err_v from None


def _check(source: str, output: str) -> Law:
    # Python breaks lines at CR LF, CR and LF: the same here, so a line number means one line to both
    source = source.replace("\r\n", "\n").replace("\r", "\n")
    # ``state NAME = EXPR`` is not Python: the keyword is blanked (same columns) and the line remembered
    lines, state_lines = source.split("\n"), set()
    for n, line in enumerate(lines):
        m = _STATE.match(line)
        if m:
            state_lines.add(n + 1)
            lines[n] = m.group(1) + " " * 5 + m.group(2) + line[m.end():]
    text = "\n".join(ln.lstrip() if (k + 1) in state_lines else ln for k, ln in enumerate(lines))
    shift = {k + 1: len(ln) - len(ln.lstrip()) for k, ln in enumerate(lines) if (k + 1) in state_lines}
    try:
        with _AST_LOCK:
            tree = ast.parse(text, mode="exec")
    except SyntaxError as exc:
        line, col = exc.lineno or 1, (exc.offset or 1) - 1 + shift.get(exc.lineno or 1, 0)
        pt = _syntax_pt(exc.msg)
        raise _Refused((line, col), f"not valid syntax ({exc.msg})", f"sintaxe inválida: {pt}" if pt else "sintaxe inválida") from None
    except (RecursionError, MemoryError):  # Python's own parser gave up on the nesting
        raise _Refused((1, 0), f"nested more than {MAX_DEPTH} levels", f"aninhada em mais de {MAX_DEPTH} níveis") from None
    except ValueError as exc:
        raise _Refused((1, 0), f"cannot be read ({str(exc).split(';')[0]})",
                       f"não pôde ser lida ({str(exc).split(';')[0]})") from None
    for node in ast.walk(tree):  # columns as the student wrote them
        if getattr(node, "lineno", None) in shift:
            node.col_offset += shift[node.lineno]
        if getattr(node, "end_lineno", None) in shift and node.end_col_offset is not None:
            node.end_col_offset += shift[node.end_lineno]
    if _depth(tree) > MAX_DEPTH:
        raise _Refused((1, 0), f"nested more than {MAX_DEPTH} levels", f"aninhada em mais de {MAX_DEPTH} níveis")
    for stmt in tree.body:
        if _chain(stmt) > MAX_CHAIN:
            raise _Refused(stmt, f"an expression of more than {MAX_CHAIN} chained operations: split it over several"
                           " lines (s1 = ...; s2 = s1 + ...)", f"uma expressão com mais de {MAX_CHAIN} operações"
                           " encadeadas: divida-a em várias linhas (s1 = ...; s2 = s1 + ...)")
    if len(tree.body) > MAX_STATEMENTS:
        raise _Refused(tree.body[MAX_STATEMENTS], f"more than {MAX_STATEMENTS} statements",
                       f"mais de {MAX_STATEMENTS} comandos")
    if _branches(tree) > MAX_BRANCHES:
        raise _Refused((1, 0), f"more than {MAX_BRANCHES} branching operations (a if c else b, and, or, chained"
                       " comparisons, %, min, max, clip, sign): the compiler's time grows too fast with them",
                       f"mais de {MAX_BRANCHES} operações que ramificam (a if c else b, and, or, comparações"
                       " encadeadas, %, min, max, clip, sign): o tempo do compilador cresce rápido demais com elas")
    starts = {}
    for stmt in tree.body:
        starts.setdefault(stmt.lineno, []).append(stmt)
    for line in sorted(state_lines):  # a state line is one declaration, begun on that line
        found = starts.get(line, [])
        if len(found) != 1:
            where = (line, found[1].col_offset) if len(found) > 1 else (line, max(0, shift.get(line, 0) - 6))
            raise _Refused(where, "a state line declares one state: state NAME = VALUE, alone on its line",
                           "uma linha state declara um estado: state NOME = VALOR, sozinho na linha")

    outputs = OUTPUTS[output]
    states, inits, body = [], [], []
    known = set(INPUTS)
    sets = set()
    for stmt in tree.body:
        if stmt.lineno in state_lines:
            if body:
                raise _Refused(stmt, "declare the states first, before the law's statements",
                               "declare os estados primeiro, antes dos comandos da lei")
            if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1 and isinstance(stmt.targets[0], ast.Name)):
                raise _Refused(stmt, "a state is declared as: state NAME = VALUE", "um estado se declara assim: state NOME = VALOR")
            name = stmt.targets[0].id
            _name_ok(stmt.targets[0])
            if name in INPUTS:
                raise _Refused(stmt.targets[0], f"'{name}' is an input, not a state", f"'{name}' é uma entrada, não um estado")
            if name in ("v", "u", "i_ref"):
                raise _Refused(stmt.targets[0], f"'{name}' is an output: keep its previous value in a state of its own"
                               f" (e.g. state {name}1 = 0)", f"'{name}' é uma saída: guarde o valor anterior num estado"
                               f" próprio (p. ex. state {name}1 = 0)")
            if name in states:
                raise _Refused(stmt.targets[0], f"state '{name}' is declared twice", f"o estado '{name}' foi declarado duas vezes")
            _expr(stmt.value, set(PARAMETERS) | {"T0"}, initial=True)
            if len(states) == MAX_STATES:
                raise _Refused(stmt, f"more than {MAX_STATES} states", f"mais de {MAX_STATES} estados")
            states.append(name)
            inits.append(stmt.value)
            known.add(name)
            continue
        if isinstance(stmt, ast.Expr):
            raise _Refused(stmt, "a line that sets nothing (write NAME = EXPR)", "uma linha que não atribui nada (escreva NOME = EXPR)")
        if isinstance(stmt, ast.Assign):
            if len(stmt.targets) != 1 or not isinstance(stmt.targets[0], ast.Name):
                raise _Refused(stmt, "assign one name at a time (NAME = EXPR)", "atribua um nome por vez (NOME = EXPR)")
            target, value = stmt.targets[0], stmt.value
        elif isinstance(stmt, ast.AugAssign):
            if not isinstance(stmt.target, ast.Name) or not isinstance(stmt.op, _AUG):
                raise _Refused(stmt, "only += -= *= /= on a name", "só += -= *= /= sobre um nome")
            target, value = stmt.target, stmt.value
            if target.id not in known:
                raise _Refused(target, f"'{target.id}' is not defined yet", f"'{target.id}' ainda não foi definido")
        elif isinstance(stmt, ast.AnnAssign):
            raise _Refused(stmt, "no type annotations", "sem anotações de tipo")
        else:
            en, pt = _NAMES.get(type(stmt), (type(stmt).__name__, type(stmt).__name__))
            raise _Refused(stmt, f"{en} is not part of the law language", f"{pt} não faz parte da linguagem da lei")
        _expr(value, known)
        _name_ok(target)
        name = target.id
        if name in INPUTS:
            raise _Refused(target, f"'{name}' is an input: it cannot be assigned", f"'{name}' é uma entrada: não pode ser atribuída")
        if name in ("v", "u", "i_ref") and name not in outputs:
            why = ("with law.output = 'u' the law sets only u (the inner loop sets v)",
                   "com law.output = 'u' a lei define só u (a malha interna define v)")
            raise _Refused(target, f"'{name}': {why[0]}", f"'{name}': {why[1]}")
        if name in outputs:
            sets.add(name)
        known.add(name)
        body.append(stmt)
    main = outputs[0]
    if main not in sets:
        en = f"the law never sets {main}" + (" (for an outer law that sets u, choose law.output = 'u')" if output == "v" else "")
        pt = f"a lei nunca define {main}" + (" (para uma lei externa que define u, escolha law.output = 'u')" if output == "v" else "")
        last = len(lines)
        raise _Refused((last, 0), en, pt)
    return Law(source, output, tuple(states), tuple(inits), tuple(body), frozenset(sets))


#: CPython 3.11's syntax messages a law meets, in Portuguese (a student reading pt-BR saw "(invalid syntax)")
_SYNTAX_PT = (
    (re.compile(r"^invalid syntax\. Perhaps you forgot a comma\?$"), "faltou uma vírgula?"),
    (re.compile(r"^invalid syntax$"), ""),
    (re.compile(r"^unexpected indent$"), "recuo inesperado no começo da linha"),
    (re.compile(r"^unindent does not match any outer indentation level$"), "recuo que não bate com o das linhas acima"),
    (re.compile(r"^'(.)' was never closed$"), "o '{0}' não foi fechado"),
    (re.compile(r"^unmatched '(.)'$"), "'{0}' sem o par que ele fecha"),
    (re.compile(r"^closing parenthesis '(.)' does not match opening parenthesis '(.)'.*$"), "o '{0}' não fecha o '{1}'"),
    (re.compile(r"^invalid decimal literal$"), "número mal escrito (2 * x, não 2x; decimal com ponto, 0.5)"),
    (re.compile(r"^unterminated string literal.*$"), "aspas sem fim (a linguagem não tem textos)"),
    (re.compile(r"^cannot assign to .*$"), "à esquerda do = só vai um nome: nome = expressão"),
    (re.compile(r"^expected '(.)'$"), "faltou '{0}'"),
)


def _syntax_pt(msg: str) -> str:
    """Python's syntax message in Portuguese, or "" (the line and column are said anyway)."""
    for pattern, pt in _SYNTAX_PT:
        m = pattern.match(msg or "")
        if m:
            return pt.format(*m.groups())
    return ""


def _name_ok(node: ast.Name) -> None:
    if node.id.startswith("_"):
        raise _Refused(node, f"names may not start with '_' ({node.id})", f"nomes não podem começar com '_' ({node.id})")
    if node.id in FUNCTIONS or node.id == "state":
        raise _Refused(node, f"'{node.id}' is a function of the language, not a name to assign",
                       f"'{node.id}' é uma função da linguagem, não um nome para atribuir")


def _number(node: ast.Constant) -> float:
    v = node.value
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        if isinstance(v, str):
            raise _Refused(node, "a string is not part of the law language", "um texto (string) não faz parte da linguagem da lei")
        if isinstance(v, bool):
            return float(v)
        raise _Refused(node, f"{type(v).__name__} is not a number the law can use", f"{type(v).__name__} não é um número que a lei aceite")
    try:
        f = float(v)
    except OverflowError:
        f = math.inf
    if not math.isfinite(f):
        raise _Refused(node, "a number beyond the float range", "um número fora do alcance de ponto flutuante")
    return f


def _expr(node: ast.expr, known: set, initial: bool = False) -> None:
    """Refuse anything but the language's expressions (and names not ``known``)."""
    stack = [node]
    while stack:
        n = stack.pop()
        if isinstance(n, ast.Constant):
            _number(n)
        elif isinstance(n, ast.Name):
            if n.id in FUNCTIONS:
                raise _Refused(n, f"'{n.id}' is a function: call it, {n.id}(...)", f"'{n.id}' é uma função: chame-a, {n.id}(...)")
            if n.id not in known:
                if initial and n.id in INPUTS:
                    raise _Refused(n, f"a state's initial value may use numbers and parameters, not '{n.id}'",
                                   f"o valor inicial de um estado usa números e parâmetros, não '{n.id}'")
                raise _Refused(n, f"'{n.id}' is not defined (inputs: {', '.join(INPUTS)})",
                               f"'{n.id}' não está definido (entradas: {', '.join(INPUTS)})")
        elif isinstance(n, ast.BinOp):
            if type(n.op) not in _BINOPS:
                raise _Refused(n, "this operator is not part of the law language (use + - * / % **)",
                               "este operador não faz parte da linguagem da lei (use + - * / % **)")
            if isinstance(n.op, ast.Pow):
                p = n.right
                sign = 1.0
                if isinstance(p, ast.UnaryOp) and isinstance(p.op, (ast.USub, ast.UAdd)):
                    sign, p = (-1.0 if isinstance(p.op, ast.USub) else 1.0), p.operand
                if not isinstance(p, ast.Constant) or abs(sign * _number(p)) > MAX_EXPONENT:
                    raise _Refused(n.right, f"the exponent of ** must be a number with |p| <= {MAX_EXPONENT:g}"
                                   " (write exp(b * log(a)) otherwise)",
                                   f"o expoente de ** deve ser um número com |p| <= {MAX_EXPONENT:g}"
                                   " (senão escreva exp(b * log(a)))")
                stack.append(n.left)
                continue
            stack.extend((n.left, n.right))
        elif isinstance(n, ast.UnaryOp):
            if not isinstance(n.op, (ast.USub, ast.UAdd, ast.Not)):
                raise _Refused(n, "this operator is not part of the law language", "este operador não faz parte da linguagem da lei")
            stack.append(n.operand)
        elif isinstance(n, ast.BoolOp):
            stack.extend(n.values)
        elif isinstance(n, ast.Compare):
            if not all(isinstance(op, _CMPS) for op in n.ops):
                raise _Refused(n, "compare with < <= > >= == != only", "compare só com < <= > >= == !=")
            stack.append(n.left)
            stack.extend(n.comparators)
        elif isinstance(n, ast.IfExp):
            stack.extend((n.test, n.body, n.orelse))
        elif isinstance(n, ast.Call):
            f = n.func
            if not isinstance(f, ast.Name) or f.id not in FUNCTIONS:
                what = f.id if isinstance(f, ast.Name) else ast.unparse(f)[:40]
                raise _Refused(n, f"'{what}' cannot be called (functions: {', '.join(FUNCTIONS)})",
                               f"'{what}' não pode ser chamada (funções: {', '.join(FUNCTIONS)})")
            if n.keywords:
                raise _Refused(n, f"{f.id}(...) takes no named arguments", f"{f.id}(...) não aceita argumentos nomeados")
            lo, hi = FUNCTIONS[f.id]
            if not lo <= len(n.args) <= hi:
                want = str(lo) if lo == hi else f"{lo} to {hi}"
                want_pt = str(lo) if lo == hi else f"{lo} a {hi}"
                raise _Refused(n, f"{f.id}(...) takes {want} arguments (got {len(n.args)})",
                               f"{f.id}(...) recebe {want_pt} argumentos (recebeu {len(n.args)})")
            stack.extend(n.args)
        else:
            en, pt = _NAMES.get(type(n), (type(n).__name__, type(n).__name__))
            raise _Refused(n, f"{en} is not part of the law language", f"{pt} não faz parte da linguagem da lei")


# ---- code generation -------------------------------------------------------------------------
class _Rename(ast.NodeTransformer):
    """Every name of the law becomes ``v_NAME``, every function one of ours, every number a float."""

    def visit_Name(self, node):
        return ast.copy_location(ast.Name(id=f"v_{node.id}", ctx=node.ctx), node)

    def visit_Call(self, node):
        args = [self.visit(a) for a in node.args]
        return ast.copy_location(ast.Call(func=ast.Name(id=f"_f_{node.func.id}", ctx=ast.Load()), args=args,
                                          keywords=[]), node)

    def visit_Constant(self, node):
        return ast.copy_location(ast.Constant(value=float(node.value)), node)

    def visit_BinOp(self, node):
        """``a ** p`` as ``_f_pow(a, p)``: CPython folds a constant ``(-1.0) ** 0.5`` into a complex
        number (numba cannot type it); the function gives NaN, as the controller's FPU would."""
        node = self.generic_visit(node)
        if isinstance(node.op, ast.Pow):
            return ast.copy_location(ast.Call(func=ast.Name(id="_f_pow", ctx=ast.Load()), args=[node.left, node.right],
                                              keywords=[]), node)
        return node


def _py_sqrt(a):
    return math.sqrt(a) if a >= 0 else math.nan


def _py_log(a):
    return math.log(a) if a > 0 else (-math.inf if a == 0 else math.nan)


def _py_pow(a, p):
    try:
        return math.pow(a, p)
    except ValueError:  # a negative number to a fractional power
        return math.nan
    except OverflowError:
        return math.inf


_HELPERS_PY = {"_f_pow": _py_pow, "_f_min": min, "_f_max": max, "_f_abs": abs, "_f_sqrt": _py_sqrt, "_f_exp": math.exp,
               "_f_log": _py_log, "_f_sin": math.sin, "_f_cos": math.cos, "_f_tanh": math.tanh,
               "_f_clip": lambda a, lo, hi: min(max(a, lo), hi),
               "_f_sign": lambda a: 1.0 if a > 0 else (-1.0 if a < 0 else a)}


def python_source(law: Law, state_base: int, slots: dict[str, int]) -> str:
    """The Python source numba compiles: ``law(inp, S) -> output``.

    ``inp`` holds :data:`INPUTS` in order; the states live in ``S[state_base:]``; ``slots`` names
    the ``S`` index where each extra output (``u``, ``i_ref``) is recorded.
    """
    lines = ["def law(inp, S):"]
    for j, name in enumerate(INPUTS):
        lines.append(f"    v_{name} = inp[{j}]")
    for j, name in enumerate(law.states):
        lines.append(f"    v_{name} = S[{state_base + j}]")
    for stmt in law.body:
        lines.append("    " + ast.unparse(_Rename().visit(_copy(stmt))))
    for j, name in enumerate(law.states):
        lines.append(f"    S[{state_base + j}] = v_{name}")
    main = OUTPUTS[law.output][0]
    for name in OUTPUTS[law.output][1:]:
        if name in law.sets and name in slots:
            lines.append(f"    S[{slots[name]}] = v_{name}")
    lines.append(f"    return v_{main}")
    return "\n".join(lines) + "\n"


def numba_signature():
    """``float64(inp, S)``: the type of every compiled law (:func:`maglev.lawbuild.numba_signature`)."""
    from maglev.lawbuild import numba_signature as signature  # lazy: numba's import waits for the first law

    return signature()


@dataclass(frozen=True)
class CompiledLaw:
    law: Law
    fn: object  #: the numba function ``law(inp, S) -> float``
    code: str  #: the Python source it was compiled from


#: compiled laws one process keeps (each a dispatcher and its object code: ~0.1-1 MB loaded from the
#: cache); one evicted loads again from numba's cache in milliseconds
KEPT_LAWS = 16


@lru_cache(maxsize=KEPT_LAWS)
def compile_law(source: str, output: str, state_base: int, slots: tuple[tuple[str, int], ...] = ()) -> CompiledLaw:
    """Check and compile a law; the same text, output and layout compile once per machine.

    ``slots`` pairs an extra output (``u``, ``i_ref``) with the ``S`` index where it is recorded. The
    compile runs in a compiler process bounded in time and memory (:mod:`maglev.lawbuild`), never here.
    """
    law = check(source, output)
    code = python_source(law, state_base, dict(slots))
    from maglev import lawbuild  # lazy: numba's import (~0.3 s) waits for the first law, so `import maglev` is fast

    return CompiledLaw(law, lawbuild.native(code), code)


def parameters(cfg, p, comp: tuple[float, float]) -> dict[str, float]:
    """T0 and :data:`PARAMETERS` as the controller knows them: ``comp`` the (m, k) of eq. 36's model, ``p`` the
    plant (:class:`maglev.plant.PabstParams`), ``cfg`` the run's configuration."""
    return {"T0": cfg.sampling.T0, "m": comp[0], "k": comp[1], "g": p.g, "R": p.R, "L1": p.L1, "D": p.D,
            "f_e": p.f_e, "x_min": p.x_min, "v_max": cfg.limits.v_max}


PY_SLOTS = (("u", 0), ("i_ref", 1))  #: where :func:`python_law` records u and i_ref: ``S[0]``, ``S[1]``
PY_STATE_BASE = 2  #: ... and the law's states from ``S[2]`` on


@lru_cache(maxsize=KEPT_LAWS)
def python_law(source: str, output: str):
    """The checked law as plain Python (no numba): ``(law, fn)``, ``fn(inp, S) -> output`` with ``S`` laid out as
    :data:`PY_SLOTS` and :data:`PY_STATE_BASE` say. For analysis (maglev/design/as_built.py linearizes it), not
    for runs: the same source numba compiles, the names renamed as there, run with no builtins."""
    law = check(source, output)
    code = python_source(law, PY_STATE_BASE, dict(PY_SLOTS))
    env = {"__builtins__": {}, **_HELPERS_PY}
    exec(compile(code, "<law>", "exec"), env)  # the checked tree, every name renamed
    return law, env["law"]


# ---- shipped examples ------------------------------------------------------------------------------
EXAMPLES = Path(__file__).parent / "laws"  #: ``NAME.law``: a preset's controller written in the language


def example(preset: str) -> str:
    """The shipped law of ``preset`` (its built-in controller, same samples), else the pabst-pd one."""
    path = EXAMPLES / f"{preset}.law"
    return (path if path.is_file() and "/" not in preset else EXAMPLES / "pabst-pd.law").read_text(encoding="utf-8")


# ---- from python-control -------------------------------------------------------------------------
def from_control(T0: float, outer=None, inner=None, method: str = "zoh", outer_sets: str = "u",
                 bias: dict | None = None) -> str:
    """The law of controllers designed with python-control, as text (read it, edit it, run it).

    ``outer`` acts on ``e = r - x`` and gives ``u`` [m/s^2]; ``inner`` acts on ``e = i_ref - i`` and
    gives ``v`` [V]. Each is a ``control.TransferFunction`` or ``StateSpace``, SISO: discrete with
    ``dt = T0``, or continuous and then discretized by ``method`` (``control.c2d``). With the outer
    alone the law sets ``u`` (``law.output = "u"``: eq. 36 and the configured inner PID kept); with
    both it is the whole controller, the feedback linearization of eq. 36 between them; with the inner
    alone ``i_ref = r`` (the current loop alone, ``outer.kind = "none"``).

    ``outer_sets = "i_ref"`` (with ``inner``): the outer controller gives the current reference itself, a
    linear design about an operating point with no eq. 36 between the two (the z-plane designer's outer
    loop, :mod:`maglev.design.zdesigner`, designs on ``i_ref -> x``). ``bias`` adds the operating point's
    values to the outputs (``{"u": u_e, "i_ref": i_e, "v": v_e}``): a controller designed on deviations
    then holds the equilibrium from its first sample with its states at 0.

    >>> import control as ct
    >>> C = ct.tf([331537.1, -651537.1, 320000.0], [1.0, -1.0, 0.0], 1 / 2000)  # a PD, eqs. 43-45
    >>> text = from_control(1 / 2000, outer=C)
    """
    if outer is None and inner is None:
        raise ValueError("from_control: give outer, inner or both")
    if outer_sets not in ("u", "i_ref") or (outer_sets == "i_ref" and (outer is None or inner is None)):
        raise ValueError("from_control: outer_sets is 'u', or 'i_ref' with both outer and inner given")
    bias = {k: float(v) for k, v in (bias or {}).items()}
    if not set(bias) <= {"u", "i_ref", "v"} or not all(math.isfinite(v) for v in bias.values()):
        raise ValueError("from_control: bias takes finite values for 'u', 'i_ref' and 'v'")
    lines = [f"# from python-control, T0 = {T0!r} s"]
    states, body = [], []
    for name, sys, err in (("o", outer, "r - x"), ("n", inner, "i_ref - i" if outer is not None else "r - i")):
        if sys is None:
            continue
        A, B, C, D = _discrete_ss(sys, T0, method, "outer" if name == "o" else "inner")
        n = A.shape[0]
        states += [f"state {name}{j} = 0" for j in range(n)]
        y = (outer_sets if name == "o" else "v")
        body.append(f"e_{name} = {err}")
        terms = [f"{float(C[0, j])!r} * {name}{j}" for j in range(n)] + [f"{float(D[0, 0])!r} * e_{name}"]
        if bias.get(y, 0.0):
            terms.insert(0, repr(bias[y]))
        body.append(f"{y} = " + " + ".join(terms))
        for j in range(n):
            body.append(f"{name}{j}_next = " + " + ".join([f"{float(A[j, k])!r} * {name}{k}" for k in range(n)]
                                                          + [f"{float(B[j, 0])!r} * e_{name}"]))
        body += [f"{name}{j} = {name}{j}_next" for j in range(n)]
        if name == "o" and inner is not None and outer_sets == "u":
            body.append("u = min(u, 0)   # the magnet can only pull")
            body.append("i_ref = max(x, 0) * sqrt(-m * u / k)   # eq. 36")
    text = "\n".join(lines + states + body) + "\n"
    check(text, "v" if inner is not None else "u")
    return text


def _discrete_ss(sys, T0: float, method: str, which: str):
    import control as ct  # lazy: python-control (~0.5 s) for from_control only; `import maglev` stays fast

    if not (isinstance(sys, (ct.TransferFunction, ct.StateSpace)) and sys.ninputs == 1 and sys.noutputs == 1):
        raise ValueError(f"from_control: {which} must be a SISO control.TransferFunction or StateSpace")
    if sys.isctime():
        sys = ct.c2d(sys, T0, method=method)
    elif sys.dt is not True and abs(sys.dt - T0) > 1e-9 * T0:
        raise ValueError(f"from_control: {which} has dt = {sys.dt!r} s; the lab samples at T0 = {T0!r} s")
    ss = ct.ss(sys)
    A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (ss.A, ss.B, ss.C, ss.D))
    if A.size == 0:
        A, B, C = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    return A, B, C, D
