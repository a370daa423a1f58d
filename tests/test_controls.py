"""The control table (maglev/controls.py): every worksheet's open keys have a control in its lab, every
control is a real, translated field, and the table is served as the lab builds it."""

from __future__ import annotations

import math

import pytest
from fastapi.testclient import TestClient

from maglev.config import list_presets, load_config
from maglev.controls import CONTROLS, KINDS, TABS, control_for, controls_for, format_number, label_of, parse_numbers
from maglev.labs import LabLibrary
from tests.test_labs import LABS


@pytest.mark.parametrize("preset", list_presets())
def test_every_control_is_a_real_field_with_both_languages(preset):
    cfg = load_config(preset)
    for c in controls_for(cfg):
        assert c.kind in KINDS and c.tab in TABS and c.pt and c.en and c.pt != c.key
        obj = cfg
        for part in c.key.split("."):
            obj = getattr(obj, part)  # a field of this configuration
        if c.kind == "choice":
            assert obj in [ch.value for ch in c.choices], (c.key, obj)
            assert all(ch.pt and ch.en for ch in c.choices)
        if c.kind == "slider":
            lo, hi = c.range(cfg)
            assert lo is not None and hi is not None and lo < hi, c.key
            load_config(preset, overrides={c.key: lo / c.scale})  # the slider's ends validate
            load_config(preset, overrides={c.key: hi / c.scale})


def test_every_key_a_shipped_worksheet_opens_has_a_control_in_its_lab():
    lib = LabLibrary(LABS, compute=False)
    lib.refresh()
    assert not lib.errors, lib.errors
    missing = []
    for ws in lib.list():
        for s in ws.header.steps:
            cfg = ws.config(s.id)
            for key in ws.open_controls(s.id):
                if not any(control_for(ws.config(o.id), key) for o in ws.header.steps):
                    missing.append((ws.id, s.id, key))
            del cfg
    assert not missing, missing


def test_the_inner_loop_lab_has_the_discretization_and_printed_equation_controls():
    keys = [c.key for c in controls_for(load_config("pabst-inner"))]
    for k in ("inner.discretization", "inner.literal_eq41", "inner.literal_eq53", "inner.anti_aliasing"):
        assert k in keys
    # a regulator's lab offers no reference (Elias et al. regulate at y0)
    assert "reference.kind" not in [c.key for c in controls_for(load_config("elias-ts-fuzzy"))]
    assert label_of("limits.v_max", "pt") == "Limite de tensão v_max"


def test_numbers_are_written_and_read_the_students_way():
    assert format_number(0.0123, "pt") == "0,0123" and format_number(0.0123, "en") == "0.0123"
    assert format_number(2500.0, "pt") == "2500"  # no thousands separator to misread
    assert parse_numbers("-8, -9; -10") == [-8.0, -9.0, -10.0]
    assert parse_numbers("-0,5; 1,25") == [-0.5, 1.25]
    assert parse_numbers("0,5", count=1) == [0.5]
    assert parse_numbers("-12,-15,-20") == [-12.0, -15.0, -20.0]
    with pytest.raises(ValueError):
        parse_numbers("-30, nan")


def test_controls_api_serves_the_table():
    from app.main import create_app
    from app.settings import Settings

    with TestClient(create_app(Settings(), live_lab=False)) as c:
        r = c.get("/api/presets/pabst-inner/controls")
        assert r.status_code == 200
        items = {i["key"]: i for i in r.json()["controls"]}
        d = items["inner.discretization"]
        assert d["kind"] == "choice" and [ch["value"] for ch in d["choices"]] == [1, 2, 3]
        assert d["label"]["pt"].startswith("Discretização") and d["label"]["en"].startswith("PID")
        assert items["sampling.f0"]["unit"] == "Hz" and items["sampling.f0"]["min"] == 200.0 and items["sampling.f0"]["max"] == 20000.0
        assert c.get("/api/presets/nope/controls").status_code == 404
    assert len({(c.key, c.tab) for c in CONTROLS}) >= 40 and all(math.isfinite(c.scale) for c in CONTROLS)


def test_no_single_number_box_promises_what_an_empty_box_does():
    """viser's number box ignores an empty input (viser/client/.../NumberInput.tsx: "Ignore empty / partial
    input"): a hint or label that says "vazio: ..." on a ``number`` control promised what the box cannot do
    (the walk emptied the offset-mass box: the session kept 50 g). Text boxes (``numbers``) can be empty."""
    from maglev.controls import CONTROLS

    for c in CONTROLS:
        if c.kind == "number":
            words = " ".join(filter(None, (c.pt, c.en, c.hint_pt, c.hint_en))).lower()
            assert "vazio" not in words and "empty" not in words, (c.key, words)
