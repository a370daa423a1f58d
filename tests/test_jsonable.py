"""The one JSON cleaner (maglev/jsonable.py) and the one ZOH (maglev/design/loop.py:zoh)."""

import json
import math

import control as ct
import numpy as np
import pytest

from maglev.design.loop import zoh
from maglev.jsonable import jsonable


def test_every_kind_the_callers_hand_it():
    doc = {1: np.float32(0.5), "nan": float("nan"), "inf": np.float64("inf"), "n": np.int64(3), "b": np.bool_(True),
           "pole": complex(-1.5, 2.0), "cpole": np.complex128(complex(0.5, float("nan"))),
           "arr": np.array([1.0, np.nan]), "rows": (np.arange(2), [np.bool_(False)]), "s": "x", "none": None}
    out = jsonable(doc)
    assert out == {"1": 0.5, "nan": None, "inf": None, "n": 3, "b": True, "pole": {"re": -1.5, "im": 2.0},
                   "cpole": {"re": 0.5, "im": None}, "arr": [1.0, None], "rows": [[0, 1], [False]], "s": "x", "none": None}
    assert type(out["n"]) is int and type(out["b"]) is bool and type(out["rows"][1][0]) is bool
    json.dumps(out, allow_nan=False)  # a valid document


def test_a_design_reports_verdicts_are_booleans():
    """The report's cleaner made numpy booleans 1.0 (Specht's paper check 'agrees'); they are true/false."""
    from maglev.config import load_config
    from maglev.engine import make_model

    doc = make_model(load_config("specht-observer")).design().to_json()
    assert {type(e["agrees"]) for e in doc["paper_check"]} == {bool}


@pytest.mark.parametrize("T", [1e-4, 5e-4])
def test_zoh_is_python_controls_c2d_for_one_input_and_many(T):
    A = np.array([[0.0, 1.0], [244.75, -0.02]])
    b = np.array([0.0, -9.81])
    Phi, gam = zoh(A, b, T)
    ref = ct.c2d(ct.ss(A, b.reshape(2, 1), np.eye(2), np.zeros((2, 1))), T, method="zoh")
    assert np.allclose(Phi, ref.A, rtol=1e-12, atol=0) and gam.shape == (2,)
    assert np.allclose(gam, ref.B[:, 0], rtol=1e-12, atol=1e-18)
    Phi2, Gam2 = zoh(A, np.column_stack([b, 2 * b]), T)
    assert Gam2.shape == (2, 2) and np.array_equal(Phi2, Phi) and np.allclose(Gam2[:, 1], 2 * gam, rtol=1e-12)
    assert math.isclose(Phi[0, 0], math.cosh(math.sqrt(244.75) * T), rel_tol=1e-6)  # the unstable pair
