"""The operations docs/deploy.md gives an admin, checked where this machine can check them."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
UNIT = ROOT / "deploy" / "maglev-lab.service"


def test_the_systemd_unit_is_accepted_by_systemd():
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("no systemd-analyze here")
    out = subprocess.run([tool, "verify", str(UNIT)], capture_output=True, text=True, timeout=60)
    # a missing /etc/maglev-lab.env or podman binary is the machine's, not the unit's
    errors = [line for line in (out.stdout + out.stderr).splitlines()
              if line.strip() and "maglev-lab.env" not in line and "podman" not in line]
    assert out.returncode == 0 or not errors, out.stdout + out.stderr


def test_the_unit_runs_the_container_as_the_docs_harden_it():
    text = UNIT.read_text()
    run = re.search(r"^ExecStart=(.*?)(?<!\\)$", text, re.M | re.S).group(1)
    for flag in ("--read-only", "--tmpfs /tmp", "--cap-drop=ALL", "no-new-privileges", "-v maglev-data:/data",
                 "-e MAGLEV_INSTRUCTOR_TOKEN", "--log-opt max-size="):
        assert flag in run, flag
    assert "Restart=on-failure" in text and "EnvironmentFile=/etc/maglev-lab.env" in text
    docs = (ROOT / "docs" / "deploy.md").read_text()
    assert docs.count("deploy/maglev-lab.service") >= 2  # Portuguese and English


def test_every_example_token_in_the_docs_is_one_the_service_accepts():
    """The docs' examples had 12- and 14-character tokens, which `maglev-lab serve` refuses (16)."""
    import re

    root = Path(__file__).resolve().parent.parent
    files = [*sorted((root / "docs").glob("*.md")), root / "README.md", *sorted((root / "deploy").glob("*.*"))]
    found = []
    for f in files:
        for m in re.finditer(r"MAGLEV_INSTRUCTOR_TOKEN[=:]\s*['\"]?([^\s'\"\\]+)", f.read_text(encoding="utf-8")):
            value = m.group(1)
            if value.startswith(("$", "...", "<")) or "CHANGE" in value:
                continue  # a placeholder, not an example to copy
            found.append((f.name, value))
    assert found, "no example token found: the pattern no longer matches the docs"
    short = [(f, v) for f, v in found if len(v) < 16]
    assert not short, f"example tokens shorter than the 16 characters the service requires: {short}"


def test_the_sizing_sections_give_the_same_figures_in_both_languages():
    """The Portuguese sizing section had other measurements than the English one."""
    from collections import Counter

    text = (Path(__file__).resolve().parent.parent / "docs" / "deploy.md").read_text(encoding="utf-8")
    pt, en = text.split("## English", 1)

    def figures(part: str) -> Counter:
        sec = part[part.index("### 5."):part.index("### 6.")]
        return Counter(x.replace(",", ".") for x in re.findall(r"\d+(?:[.,]\d+)?", sec))

    a, b = figures(pt), figures(en)
    assert a == b, f"only in Portuguese: {dict(a - b)}; only in English: {dict(b - a)}"
