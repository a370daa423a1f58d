"""The operations docs/deploy.md gives an admin (issue 28), checked where this machine can check them."""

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
