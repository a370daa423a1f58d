"""The configuration schema and the command line: every field reachable, bad input named and harmless."""

import csv
import json
import subprocess
import sys

import pytest

from maglev import ConfigError, list_presets, load_config
from maglev.cli import main


def test_presets_load_and_are_copyable_data(tmp_path):
    assert {"pabst-pid", "pabst-pd", "pabst-inner"} <= set(list_presets())
    for name in list_presets():
        cfg = load_config(name)
        assert cfg.name == name
    # a copied and edited preset is a config file
    src = (load_config.__globals__["PRESET_DIR"] / "pabst-pid.toml").read_text()
    f = tmp_path / "mine.toml"
    f.write_text(src.replace("f0 = 2000.0", "f0 = 4000.0"))
    assert load_config(config_file=f).sampling.f0 == 4000.0


def test_pabst_pid_is_the_final_design_of_section_3_2_2():
    c = load_config("pabst-pid")
    assert (c.inner.discretization, c.sampling.f0, c.limits.v_max) == (2, 2000.0, 50.0)
    assert c.inner.anti_aliasing and c.outer.kind == "pid" and c.outer.x_filter
    assert (c.reference.kind, c.reference.frequency, c.reference.amplitude, c.reference.mean) == ("sine", 2.0, 0.005, 0.02)


@pytest.mark.parametrize("key,value", [("sampling.f0", 4000), ("limits.v_max", 100), ("reference.kind", "square"),
                                       ("inner.discretization", 3), ("plant.mass", 2e-3), ("outer.kind", "pd")])
def test_dotted_overrides_reach_the_fields(key, value):
    cfg = load_config("pabst-pid", overrides={key: value})
    obj = cfg
    for part in key.split("."):
        obj = getattr(obj, part)
    assert obj == value


@pytest.mark.parametrize("overrides,needle", [
    ({"plant.mass": -1}, "plant.mass: input should be greater than 0 (got -1); allowed: > 0 and <= 10 kg"),
    ({"sampling.f0": 0}, "sampling.f0"),
    ({"sampling.f0": float("inf")}, "sampling.f0: must be a finite number"),
    ({"limits.v_max": "lots"}, "limits.v_max"),
    ({"inner.discretization": 4}, "inner.discretization"),
    ({"nonsense.key": 1}, "nonsense: unknown field"),
    ({"integration.dt": 1e-3}, "integration.dt = 0.001 s is longer than the sampling period"),
    ({"reference.kind": "sawtooth"}, "reference.kind"),
])
def test_bad_input_names_the_field_and_its_range(overrides, needle):
    with pytest.raises(ConfigError) as err:
        load_config("pabst-pid", overrides=overrides)
    assert needle in str(err.value)
    assert "\n" not in str(err.value)


def test_simulate_json_and_csv(tmp_path, capsys):
    out = tmp_path / "run.json"
    assert main(["simulate", "--preset", "pabst-pid", "--duration", "0.05", "--set", "sampling.f0=4000",
                 "--output", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set("t x x_ref c i i_ref v u".split()) <= set(doc["signals"])
    assert {"P_ex", "P_ei", "P_fd", "P_ea"} <= set(doc["metrics"])
    assert doc["config"]["sampling"]["f0"] == 4000 and len(doc["signals"]["t"]) == 500
    out_csv = tmp_path / "run.csv"
    assert main(["simulate", "--preset", "pabst-inner", "--duration", "0.01", "--output", str(out_csv)]) == 0
    rows = list(csv.reader(out_csv.open()))
    assert rows[0][:3] == ["t [s]", "x [m]", "x_ref [m]"] and len(rows) == 101
    assert "P_ei" in capsys.readouterr().out


@pytest.mark.parametrize("argv", [
    ["simulate", "--preset", "pabst-pid", "--set", "plant.mass=-1"],
    ["simulate", "--preset", "pabst-pid", "--set", "sampling.f0=nan"],
    ["simulate", "--preset", "nope"],
    ["simulate", "--preset", "pabst-pid", "--set", "novalue"],
    ["simulate", "--preset", "pabst-pid", "--duration", "-1"],
    ["simulate", "--preset", "pabst-pid", "--set", "integration.dt=0.01"],
])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(argv, tmp_path, capsys):
    out = tmp_path / "x.json"
    assert main(argv + ["--output", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("maglev-lab: error:") and "\n" not in err
    assert not out.exists() and not list(tmp_path.iterdir())


def test_design_json_has_gains_poles_and_paper_check(capsys):
    assert main(["design", "--preset", "pabst-pid", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert {"gains", "poles", "paper_check"} <= set(doc)
    entry = doc["paper_check"][0]
    assert set(entry) >= {"quantity", "paper", "computed", "agrees"}


def test_console_script_runs_in_a_fresh_process():
    res = subprocess.run([sys.executable, "-m", "maglev.cli", "simulate", "--preset", "pabst-pd", "--duration", "0.05"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "P_ex" in res.stdout
