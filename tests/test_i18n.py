"""Every label of the lab has both languages, and every one the view asks for exists."""

import re
from pathlib import Path

from app.live.i18n import _T
from maglev.controls import CONTROLS, GROUPS
from maglev.measurements import READOUTS


def test_every_translation_has_both_languages():
    for key, (pt, en) in _T.items():
        assert pt.strip() and en.strip(), key
    for c in CONTROLS:
        assert c.pt.strip() and c.en.strip() and all(ch.pt and ch.en for ch in c.choices), c.key
        assert (c.hint_pt == "") == (c.hint_en == ""), c.key
    for r in READOUTS:
        assert r.pt.strip() and r.en.strip(), r.key
    assert all(pt and en for pt, en in GROUPS.values())


def test_every_label_the_view_asks_for_exists():
    src = (Path(__file__).resolve().parent.parent / "app" / "live" / "view.py").read_text(encoding="utf-8")
    asked = set(re.findall(r"""_L\(\s*["']([a-z0-9_]+)["']\s*[,)]""", src))  # whole keys, not prefixes
    assert asked and not (asked - set(_T)), sorted(asked - set(_T))
