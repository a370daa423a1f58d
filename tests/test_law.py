"""The student's own controller: the control-law language (maglev/law.py) run by the cascade kernel.

The proof that the language says what the thesis says: examples/laws/pabst-pd.law, the whole
pabst-pd digital controller written in it, gives the built-in run's samples.
"""

from __future__ import annotations

import json
from pathlib import Path

import control as ct
import numpy as np
import pytest

import maglev
from maglev import cli
from maglev.config import ConfigError
from maglev.engine import Simulation, make_model
import maglev.law
from maglev.law import MAX_DEPTH, MAX_SOURCE, LawError, check, from_control, output_of

# the fast tier (`make check`) leaves this module out: ~15 s of servers, processes or long runs
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
PD_LAW = ROOT / "examples" / "laws" / "pabst-pd.law"  # the path: a link to maglev/laws/


def worst_relative(a: dict, b: dict) -> float:
    """Largest difference of any signal, relative to that signal's largest magnitude."""
    return max(float(np.max(np.abs(a[k] - b[k])) / max(np.max(np.abs(a[k])), 1e-300)) for k in a)


def test_the_pabst_pd_law_is_the_built_in_controller():
    built_in = maglev.simulate("pabst-pd")
    own = maglev.simulate("pabst-pd", law=PD_LAW.read_text())
    assert own.config.law.output == "v" and own.status == built_in.status == "tracking"
    assert list(own.signals) == list(built_in.signals)
    assert worst_relative(built_in.signals, own.signals) <= 1e-9
    assert own.metrics["P_ex"] == pytest.approx(built_in.metrics["P_ex"], rel=1e-9)


@pytest.mark.parametrize("preset", sorted(p.stem for p in maglev.law.EXAMPLES.glob("*.law")))
def test_every_shipped_law_is_its_presets_built_in_controller(preset):
    """maglev/laws/NAME.law (the lab's Example button) gives preset NAME's samples bitwise."""
    assert worst_relative(maglev.simulate(preset).signals,
                          maglev.simulate(preset, law=maglev.law.example(preset)).signals) == 0.0


def test_the_cli_runs_a_law_file_with_the_presets_plant_and_scenario(tmp_path):
    out = tmp_path / "run.json"
    assert cli.main(["simulate", "--preset", "pabst-pd", "--law", str(PD_LAW), "--output", str(out)]) == 0
    doc = json.loads(out.read_text())
    built_in = maglev.simulate("pabst-pd")
    own = {k: np.asarray(v, dtype=float) for k, v in doc["signals"].items()}
    assert doc["config"]["law"]["source"] == PD_LAW.read_text()
    assert worst_relative(built_in.signals, own) <= 1e-9


def test_an_outer_law_keeps_the_linearization_and_the_inner_pid():
    """A discrete python-control PD (the design's own eqs. 43-45 coefficients) as the outer controller."""
    cfg = maglev.load_config("pabst-pd")
    model = make_model(cfg)
    T0 = 1 / cfg.sampling.f0
    outer = ct.tf(list(model.outer_pid.num), [1.0, -1.0, 0.0], T0)
    text = from_control(T0, outer=outer)
    assert output_of(text) == "u"
    own = maglev.simulate("pabst-pd", law=text)
    assert own.config.law.output == "u"
    assert worst_relative(maglev.simulate("pabst-pd").signals, own.signals) <= 1e-8


def test_both_loops_from_python_control_match_without_saturation():
    """A state-space law has no velocity-form anti-windup: with the voltage never saturated it is the
    same controller (with saturation the built-in feeds back the saturated v, this law does not)."""
    cfg = maglev.load_config("pabst-pd")
    model = make_model(cfg)
    T0 = 1 / cfg.sampling.f0
    outer = ct.tf(list(model.outer_pid.num), [1.0, -1.0, 0.0], T0)
    inner = ct.tf(list(model.inner_pid.num), [1.0, -1.0, 0.0], T0)
    wide = {"limits.v_max": 1e4}
    own = maglev.simulate("pabst-pd", law=from_control(T0, outer=outer, inner=inner), overrides=wide)
    built_in = maglev.simulate("pabst-pd", overrides=wide)
    assert built_in.metrics["saturated_fraction"] == 0.0
    assert worst_relative({k: built_in.signals[k] for k in ("x", "i", "v", "u", "i_ref")},
                          {k: own.signals[k] for k in ("x", "i", "v", "u", "i_ref")}) <= 1e-8


def test_from_control_discretizes_a_continuous_system_and_refuses_another_rate():
    T0 = 1 / 2000
    pd = ct.tf([0.0139 * 11537.0, 11537.0], [1e-4, 1.0])  # a PD with a little lag, continuous
    text = from_control(T0, outer=pd)
    assert "state o0 = 0" in text and output_of(text) == "u"
    with pytest.raises(ValueError, match="dt = 0.001"):
        from_control(T0, outer=ct.tf([1.0], [1.0, -0.5], 0.001))
    with pytest.raises(ValueError, match="SISO"):
        from_control(T0, outer="not a system")


def test_a_law_is_chunked_like_any_run_and_its_states_persist():
    cfg = maglev.load_config("pabst-pd", overrides={"law.source": PD_LAW.read_text()})
    whole = maglev.simulate(cfg, duration=0.2)
    pieces = maglev.simulate(cfg, duration=0.2, chunk=0.013)
    assert worst_relative(whole.signals, pieces.signals) == 0.0


def test_a_law_comes_and_goes_on_a_running_simulation():
    sim = Simulation(maglev.load_config("pabst-pd"))
    sim.advance(0.2)
    sim.update({"law.source": PD_LAW.read_text()})
    chunk = sim.advance(0.1)
    assert chunk.status == "tracking" and len(sim.S) > 40
    with pytest.raises(ConfigError) as err:
        sim.update({"law.source": "v = x.y"})
    assert err.value.problems == ["law.source: line 1, column 5: attribute access (a.b) is not part of the law language"]
    assert err.value.problems_pt == ["law.source: linha 1, coluna 5: acesso a atributo (a.b) não faz parte da linguagem da lei"]
    assert sim.cfg.law.source == PD_LAW.read_text()  # the bad text changed nothing
    sim.update({"law.source": ""})
    assert sim.advance(0.1).status in ("tracking", "off_reference")


@pytest.mark.parametrize("law, where, what", [
    ("v = x.real", "line 1, column 5", "attribute access"),
    ("v = open('f')", "line 1, column 5", "'open' cannot be called"),
    ("v = __import__('os')", "line 1, column 5", "'__import__' cannot be called"),
    ("import os\nv = 1", "line 1, column 1", "import is not part"),
    ("from os import path\nv = 1", "line 1, column 1", "import is not part"),
    ("for n in x:\n    v = 1", "line 1, column 1", "a loop (for)"),
    ("while x:\n    v = 1", "line 1, column 1", "a loop (while)"),
    ("v = (lambda: 1)()", "line 1, column 5", "cannot be called"),
    ("f = lambda: 1\nv = 1", "line 1, column 5", "lambda is not part"),
    ("v = sum([a for a in (1, 2)])", "line 1, column 5", "'sum' cannot be called"),
    ("q = [a for a in (1, 2)]\nv = 1", "line 1, column 5", "a comprehension"),
    ("v = 'text'", "line 1, column 5", "a string"),
    ("v = x[0]", "line 1, column 5", "a subscript"),
    ("v = x ** i", "line 1, column 10", "the exponent of ** must be a number"),
    ("v = 9 ** 9 ** 9", "line 1, column 10", "the exponent of ** must be a number"),
    ("v = x ** 101", "line 1, column 10", "|p| <= 100"),
    ("v = " + "abs(" * (MAX_DEPTH + 1) + "x" + ")" * (MAX_DEPTH + 1), "line 1, column 1", f"nested more than {MAX_DEPTH}"),
    ("v = " + "-" * 3000 + "x", "line 1, column 1", f"nested more than {MAX_DEPTH}"),
    ("if x > 0:\n    v = 1", "line 1, column 1", "an if block"),
    ("def f():\n    return 1\nv = 1", "line 1, column 1", "a function definition"),
    ("x = 1\nv = x", "line 1, column 1", "'x' is an input"),
    ("v = y", "line 1, column 5", "'y' is not defined"),
    ("v = e\ne = 1", "line 1, column 5", "'e' is not defined"),
    ("state e = x\nv = e", "line 1, column 11", "a state's initial value"),
    ("v = 1\nstate e = 0", "line 2, column 7", "declare the states first"),
    ("state v = 0\nv = 1", "line 1, column 7", "'v' is an output"),
    ("_v = 1\nv = _v", "line 1, column 1", "may not start with '_'"),
    ("v = 1e999", "line 1, column 5", "beyond the float range"),
    ("v = 2j", "line 1, column 5", "complex is not a number"),
    ("v = min(x)", "line 1, column 5", "min(...) takes 2 to 16 arguments"),
    ("v = clip(x, lo=0, hi=1)", "line 1, column 5", "takes no named arguments"),
    ("v = x @ x", "line 1, column 5", "this operator is not part"),
    ("v = x if x else", "line 1, column", "not valid syntax"),
    ("u = 1", "line 1, column 1", "the law never sets v"),
])
def test_every_refused_construct_is_one_line_naming_line_and_column(law, where, what):
    with pytest.raises(LawError) as err:
        check(law, "v")
    (line,), (line_pt,) = err.value.problems, err.value.problems_pt
    assert line.startswith(f"law.source: {where}") and what in line, line
    assert line_pt.startswith("law.source: linha ") and "coluna" in line_pt, line_pt
    with pytest.raises(ConfigError):  # and nowhere does it reach the engine
        maglev.load_config("pabst-pd", overrides={"law.source": law})


def test_size_and_output_limits():
    with pytest.raises(LawError, match=f"allowed: <= {MAX_SOURCE}"):
        check("v = 1\n" + "# pad\n" * (MAX_SOURCE // 6), "v")
    with pytest.raises(LawError, match="with law.output = 'u' the law sets only u"):
        check("u = -9.81\nv = 1", "u")
    with pytest.raises(ConfigError, match="runs in the cascade architecture"):
        maglev.load_config("specht-state-feedback", overrides={"law.source": "v = 0"})


@pytest.mark.parametrize("law", ["v = 1 / (x - x)", "v = sqrt(-1 - x)", "v = log(x - x) + 0 * r",
                                 "state a = 0\na = a + 1\nv = 1 if a < 50 else 0 / 0"])
def test_a_non_finite_output_stops_the_run_and_says_why(law):
    run = maglev.simulate("pabst-pd", law=law, duration=0.1)
    assert run.status == "law_stopped" and run.metrics["diverged"]
    kinds = [e["kind"] for e in run.events]
    assert "law_not_finite" in kinds and kinds[-1] == "diverged"
    assert all(np.all(np.isfinite(s)) for s in run.signals.values())  # no non-finite sample reached the record


def test_the_cli_says_why_a_law_stopped(tmp_path, capsys):
    bad = tmp_path / "bad.law"
    bad.write_text("v = 1 / (x - x)\n")
    assert cli.main(["simulate", "--preset", "pabst-pd", "--law", str(bad)]) == 0
    assert "not a finite number" in capsys.readouterr().out
    bad.write_text("v = x.y\n")
    assert cli.main(["simulate", "--preset", "pabst-pd", "--law", str(bad)]) == 2
    assert "line 1, column 5: attribute access" in capsys.readouterr().err
    bad.write_bytes(b"v = \xff\n")
    assert cli.main(["simulate", "--preset", "pabst-pd", "--law", str(bad)]) == 2
    assert "not UTF-8" in capsys.readouterr().err


def test_the_generated_code_renames_every_name():
    """Nothing the student names can reach the host: each name becomes v_NAME, each function ours."""
    from maglev.law import compile_law

    compiled = compile_law("state e1 = 0\ne = r - x\nv = 3 * e + e1\ne1 = e", "v", 50)
    body = compiled.code.split("\n", 1)[1]
    names = {w for w in __import__("re").findall(r"[A-Za-z_]\w*", body)}
    assert names <= {"v_" + n for n in maglev.law.INPUTS} | {"v_e1", "v_e", "v_v", "inp", "S", "return"}


def test_the_rest_api_runs_a_law_and_refuses_a_bad_one_naming_line_and_column():
    from fastapi.testclient import TestClient

    from app.main import create_app
    from app.settings import Settings

    with TestClient(create_app(Settings(), live_lab=False)) as client:
        r = client.post("/api/simulate", json={"preset": "pabst-pd", "duration": 0.2, "signals": ["t", "x"],
                                               "overrides": {"law.source": PD_LAW.read_text()}})
        assert r.status_code == 200, r.text
        built_in = maglev.simulate("pabst-pd", duration=0.2)
        assert np.max(np.abs(np.asarray(r.json()["signals"]["x"]) - built_in.signals["x"])) <= 1e-9 * 0.03
        r = client.post("/api/simulate", json={"preset": "pabst-pd", "duration": 0.2,
                                               "overrides": {"law.source": "v = __import__('os')"}})
        assert r.status_code == 422 and "line 1, column 5: '__import__' cannot be called" in r.text


def test_a_live_session_compiles_at_most_one_new_law_every_two_seconds(monkeypatch):
    """Compiling takes the lab worker's CPU from every student's frames: a student who presses Apply
    in a loop with new texts gets a 'wait' instead of a compile; the same text again is free."""
    from app.live import session as live
    from app.settings import Settings

    clock = [1000.0]
    monkeypatch.setattr(live.time, "monotonic", lambda: clock[0])
    ses = live.LabSession("lawgap01", "pabst-pd", Settings())
    assert ses.apply({"law.source": "v = x.y"})  # refused by the language: no compile, no wait after it
    assert ses.apply({"law.source": "v = 10 * (r - x)"}) == []
    clock[0] += 0.5
    assert ses.apply({"law.source": "v = 20 * (r - x)"}) == ["aguarde 2 s entre duas leis novas (compilar uma ocupa o"
                                                             " servidor da turma)"]
    assert ses.cfg.law.source == "v = 10 * (r - x)"
    assert ses.apply({"law.source": "v = 10 * (r - x)", "law.output": "v"}) == []  # the running one: no compile
    assert ses.apply({"law.source": ""}) == []  # back to the preset's controller: always
    clock[0] += 2.0
    assert ses.apply({"law.source": "v = 20 * (r - x)"}) == []


def test_laws_checked_in_several_threads_at_once_never_raise_a_system_error():
    """CPython 3.11 counts syntax-tree recursion per interpreter (gh-106905): a parse interrupted by a
    collection that runs a finalizer, while another thread parses, raised "AST constructor recursion
    depth mismatch" from a student's Aplicar (CI, two laws applied together). Replayed here: threads
    check laws while garbage with finalizers makes the collector run Python inside their parses; without
    maglev.law's lock this gives several SystemErrors a run on this machine."""
    import gc
    import sys
    import threading
    import time

    class Finalized:
        def __del__(self):
            time.sleep(0)  # Python code in the collector: a point where another thread may take over

    source = "a = x\n" + "a = a * 0.99 + sqrt(abs(a))\n" * 150 + "v = a\n"
    errors: list[str] = []

    def checker() -> None:
        for _ in range(60):
            for _ in range(20):
                f = Finalized()
                f.cycle = f
            try:
                check(source, "v")
            except SystemError as exc:
                errors.append(str(exc))

    interval, threshold = sys.getswitchinterval(), gc.get_threshold()
    sys.setswitchinterval(1e-6)
    gc.set_threshold(100)
    try:
        threads = [threading.Thread(target=checker) for _ in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
    finally:
        sys.setswitchinterval(interval)
        gc.set_threshold(*threshold)
        gc.collect()
    assert errors == []
