"""CLI promise: hostile configuration input is one line naming the field, exit 2, nothing written.

Before: a non-UTF-8 ``--config``, TOML/JSON nested over 1000 levels, ``--set sampling.f0=[[[...`` and a
5000-digit integer each ended in a traceback with exit 1.
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def run(args, tmp_path):
    out = tmp_path / "run.json"
    p = subprocess.run([sys.executable, "-m", "maglev.cli", "simulate", *args, "--duration", "0.01",
                        "--output", str(out)], capture_output=True, text=True, timeout=120)
    return p, out


def _cases(tmp_path):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes("title = 'Levitação'\n".encode("latin-1"))
    deep_toml = tmp_path / "deep.toml"
    deep_toml.write_text("x = " + "[" * 1200 + "]" * 1200 + "\n")
    deep_json = tmp_path / "deep.json"
    deep_json.write_text('{"sampling": ' + "[" * 1200 + "]" * 1200 + "}")
    digits = tmp_path / "digits.json"
    digits.write_text('{"sampling": {"f0": ' + "9" * 5000 + "}}")
    return {
        "config": ["--config", str(bad)],
        "deep_toml": ["--config", str(deep_toml)],
        "deep_json": ["--config", str(deep_json)],
        "digits_file": ["--config", str(digits)],
        "set_deep": ["--preset", "pabst-pid", "--set", "sampling.f0=" + "[" * 1200],
        "set_deep_closed": ["--preset", "pabst-pid", "--set", "sampling.f0=" + "[" * 1200 + "]" * 1200],
        "set_digits": ["--preset", "pabst-pid", "--set", "sampling.f0=" + "9" * 5000],
    }


@pytest.mark.parametrize("case", ["config", "deep_toml", "deep_json", "digits_file", "set_deep",
                                  "set_deep_closed", "set_digits"])
def test_hostile_config_is_one_line_exit_2_nothing_written(case, tmp_path):
    p, out = run(_cases(tmp_path)[case], tmp_path)
    assert p.returncode == 2, (p.returncode, p.stderr[-500:])
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in p.stderr and lines[0].startswith("maglev-lab: error:"), p.stderr[-500:]
    assert len(lines[0]) < 400
    assert "sampling.f0" in lines[0] or "config file" in lines[0]
    assert not out.exists()
