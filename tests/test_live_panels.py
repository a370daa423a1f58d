"""The lab view's panels without a server (app/live/panels/): what a student reads and what the plots draw,
from real design reports, real sessions and real record blocks, by the pure functions the panels put on
screen."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.live.panels.context import fmt
from app.live.panels.controls import control_value
from app.live.panels.design import (bode_of, bode_series, design_lines, design_note, equilibrium_x, margin_lines,
                                    paper_check_lines, report_T0)
from app.live.panels.law import law_status
from app.live.panels.measurements import measurements_markdown
from app.live.panels.plots import (MIN_SPAN, PLOT_COLUMNS, follow_axis, overlay, plot_series, previous_label,
                                   reference_period, spectrum_series)
from app.live.panels.readout import readout_text
from app.live.panels.scene import camera_pose
from app.live.session import LabSession, design_of_dict
from app.settings import Settings
from maglev.config import load_config
from maglev.controls import controls_for


@pytest.fixture(scope="module")
def pid_report() -> dict:
    """pabst-pid's design report as the session holds it (a dict)."""
    return design_of_dict(load_config("pabst-pid").model_dump(mode="json"))


@pytest.fixture(scope="module")
def session() -> LabSession:
    """pabst-pid run one second at 30 frames/s (a record to measure and plot)."""
    ses = LabSession("panels01", "pabst-pid", Settings())
    now = 1000.0
    ses.tick(now)  # the first tick only starts the clock
    for _ in range(30):
        now += 1.0 / 30
        ses.tick(now)
    return ses


# -- the Projeto tab ---------------------------------------------------------------------------------
def test_the_projeto_tab_reads_the_design_in_portuguese(pid_report):
    text = "\n".join(design_lines(pid_report, "pt"))
    bode = pid_report["figures"]["outer_bode"]
    pm = fmt(bode["phase_margin_deg"], 3, lang="pt")
    assert "," in pm  # a decimal comma: 42,5
    assert f"Margem de fase PM = {pm}° em f_c = " in text
    assert "**Polos de malha fechada**" in text and "maior |z| = " in text and "estável" in text
    assert "K_p = 191,6" in text and "T_i = 2,735 ms" in text  # the inner loop's gains, in ms
    assert "Mp = " in text and " %, t_r = " in text
    assert "| margem de fase | 42,5° @ 22,8 Hz |" in text  # the loop as built, beside the design
    assert "**Conferência com a fonte" in text and "| ✘ |" in text  # the paper check, with its findings


def test_the_projeto_tab_in_english_has_decimal_points(pid_report):
    text = "\n".join(design_lines(pid_report, "en"))
    pm = fmt(pid_report["figures"]["outer_bode"]["phase_margin_deg"], 3, lang="en")
    assert "." in pm and pm in text and "K_p = 191.6" in text
    assert "Margem" not in text


def test_the_margins_say_where_they_are_read(pid_report):
    pm, gm = margin_lines(pid_report["figures"]["outer_bode"], "pt")
    assert pm.startswith("Margem de fase PM = 42,5° em f_c = 22,8 Hz")
    assert "condicionalmente estável" in gm
    assert margin_lines({"phase_margin_deg": None, "gain_margin_db": math.inf}, "pt") == \
        margin_lines({}, "pt")  # no crossing: the same two lines as no figure at all
    assert bode_of(pid_report)[0] == "outer_bode"


def test_the_paper_check_table_marks_each_entry():
    entries = [{"quantity": "|z| max", "paper": "0,95", "computed": 0.9512, "unit": "", "agrees": True},
               {"quantity": "K_p", "quantity_pt": "ganho K_p", "paper": "190", "computed": 191.62, "unit": "V/A",
                "agrees": False, "note": "a misprint", "note_pt": "um erro de impressão"}]
    pt = paper_check_lines(entries, "pt")
    assert pt[1] == "**Conferência com a fonte (valores impressos × calculados aqui)**"
    assert "| ✔ | \\|z\\| max | 0,95  | 0,9512  |  |" in pt  # a |z| does not split the cell
    assert "| ✘ | ganho K_p | 190 V/A | 191,62 V/A | um erro de impressão |" in pt
    en = paper_check_lines(entries, "en")
    assert "| ✔ | \\|z\\| max | 0.95  | 0.9512  |  |" in en and "a misprint" in "\n".join(en)
    assert paper_check_lines([], "pt") == []


def test_the_tab_says_when_there_is_nothing_to_show(pid_report):
    assert design_note(None, None, False, False, "pt") == "*calculando o projeto…*"
    assert "`singular matrix`" in design_note(None, "singular matrix", False, False, "pt")
    concealed = design_note(pid_report, None, True, False, "pt")
    assert "ocultos" in concealed and "calcule" in concealed
    assert design_note(pid_report, None, False, False, "pt") is None  # design_lines gives the text


def test_the_report_places_the_equilibrium_and_its_sampling_period(pid_report):
    x_e = equilibrium_x(pid_report)
    assert x_e == pytest.approx(pid_report["gains"]["inner_spec"]["x_e"]) and 0 < x_e < 0.05
    assert report_T0(pid_report, 1.0) == pytest.approx(1 / 2000)  # designed at f0 = 2000 Hz
    assert report_T0({}, 0.25) == 0.25
    assert equilibrium_x({"gains": {"inner_spec": {"x_e": math.nan}}}) is None


def test_the_bode_plots_take_the_finite_points(pid_report):
    mag, phase = bode_series(pid_report["figures"]["outer_bode"])
    f, db = mag
    assert len(f) == len(db) > 10 and (f > 0).all() and np.all(np.diff(f) > 0)
    assert len(phase) == 3 and (phase[2] == -180.0).all()
    assert bode_series({"omega": [1.0], "magnitude_db": [0.0]}) == (None, None)


# -- Medições ----------------------------------------------------------------------------------------
def test_the_measurements_table_with_its_values_findable(session):
    m = session.measurements()
    text = measurements_markdown(m, "pt")
    assert text.startswith("Janela: de t = 0 s até t = 0,9999 s")
    assert "| Medição | Valor |" in text
    assert "<span data-measure='P_ex'>" in text and "m²</span>" in text
    assert "Pico de \\|e_x\\| na janela" in text  # the |e_x| does not split the table
    assert "window" in m  # the session's dict is not changed
    gone = measurements_markdown({"window": (0.0, 1.0), "error": "gone:0.5"}, "pt")
    assert "t = 0,5 s" in gone and "Reiniciar" in gone


# -- the readout and the law -------------------------------------------------------------------------
def test_the_readout_says_status_and_values(session):
    text = readout_text(session, "pt")
    assert "data-status='tracking'" in text and "seguindo a referência" in text
    assert "t = 0,9999 s" in text and " mm · x_ref = " in text and "i = " in text
    assert "data-slow-client" not in text
    slow = readout_text(session, "pt", slow=12.3, frame_rate=30)
    assert "data-slow-client='12.3'" in slow and "~12 quadros/s dos 30" in slow
    assert "status" in readout_text(session, "en").lower()


def test_the_law_status_quotes_the_refused_line(session):
    assert law_status(session.cfg.law, "pt").startswith("**Em uso:** o controlador do preset")
    said = law_status(session.cfg.law, "pt", ["law.source: linha 2, coluna 5: nome desconhecido 'q'"],
                      "v = 0\nv = q + 1")
    assert said.startswith("**Lei recusada**")
    assert "- linha 2, coluna 5: nome desconhecido 'q'" in said
    assert "  2 | v = q + 1\n          ^" in said  # the caret under column 5


# -- the live plots ----------------------------------------------------------------------------------
def test_a_record_block_becomes_the_plots_curves(session):
    block = session.plot_block(200, PLOT_COLUMNS)
    t_, y = plot_series(block)
    assert t_.dtype == np.float64 and y.dtype == np.float32 and y.shape == (6, len(t_))
    assert y[0, -1] == pytest.approx(block[-1, 1] * 1e3, rel=1e-6)  # x in mm
    assert y[2, -1] == pytest.approx(block[-1, 3], rel=1e-6)  # i in A
    holed = block.copy()
    holed[3, 2] = np.nan
    assert np.isfinite(plot_series(holed)[1]).all()  # never a NaN on screen


def test_a_y_axis_follows_its_curves():
    a = np.array([1.0, 2.0], np.float32)
    lo, hi = follow_axis(None, a, min_span=0.5)
    assert (lo, hi) == pytest.approx((0.9, 2.1))
    assert follow_axis((lo, hi), a, min_span=0.5) is None  # inside, and not four times too wide: kept
    assert follow_axis((0.0, 100.0), a, min_span=0.5) is not None  # the curves fill too little of it
    ripple = np.array([5.0, 5.0001])
    lo, hi = follow_axis(None, ripple, min_span=MIN_SPAN["x"])
    assert hi - lo == pytest.approx(1.2 * MIN_SPAN["x"])  # a micrometre ripple is not drawn full height
    assert follow_axis(None, np.array([np.inf, 1.0]), min_span=0.5) is None


def test_the_previous_run_on_this_runs_axis(session):
    t_prev = np.linspace(0.0, 1.0, 11)
    t_now = t_prev + 0.5
    moved = overlay(t_now, t_prev, t_prev.copy(), None)
    assert moved.dtype == np.float32 and moved[-1] == pytest.approx(1.0) and moved[0] == pytest.approx(0.0)
    assert overlay(t_now, t_prev, t_prev.copy(), 0.4)[0] == pytest.approx(0.1)  # moved 0.4 (whole periods), not 0.5
    assert reference_period(session.cfg.reference) in (None, 1.0 / session.cfg.reference.frequency)
    label = previous_label({}, session.cfg, {"sampling.f0": 1000.0}, "pt")
    assert label.startswith("antes (") and "2000 Hz" in label
    assert previous_label({"sampling.f0": 1000.0}, session.cfg, {"sampling.f0": 1000.0}, "pt") is None


def test_the_spectrum_in_db_with_the_nyquist_spike():
    f = np.linspace(0.0, 1000.0, 2001)
    a = np.where(f > 0, 1.0 / np.maximum(f, 1e-9), 0.0)
    f2, db, nyq = spectrum_series(f, a, f0=1000.0)
    assert len(f2) <= 600 and (f2 > 0).all()
    assert db.max() - db.min() <= 120.0 + 1e-9
    assert f2[int(np.argmax(nyq))] == pytest.approx(500.0, rel=0.02)  # f0/2
    assert spectrum_series(np.array([0.0, 1.0]), np.array([1.0, 1.0]), 1000.0) is None


# -- the scene and the controls ------------------------------------------------------------------------
def test_a_narrow_screen_looks_lower_and_to_the_side():
    (p, look), (pn, lookn) = camera_pose(0.1, -0.03, 0.02, False), camera_pose(0.1, -0.03, 0.02, True)
    assert look == (0.0, 0.0, -0.03)
    assert lookn[2] < look[2] and lookn[1] > 0 and pn[0] > p[0]


def test_a_control_shows_the_configurations_value(session):
    by_key = {c.key: c for c in controls_for(session.cfg)}
    f0 = by_key["sampling.f0"]
    assert control_value(session, f0, False, "pt") == pytest.approx(2000.0)
    assert control_value(session, f0, True, "pt") == "2000 Hz"  # a locked control is its text
    assert control_value(session, by_key["inner.literal_eq41"], True, "pt") == "não"
