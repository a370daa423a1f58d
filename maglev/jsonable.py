"""Values made fit for JSON: the one cleaner the CLI, the design report, the exports, the worksheet
routes and the computations use.

- mappings -> dicts with string keys; lists, tuples and arrays -> lists;
- numpy scalars -> Python numbers (``np.bool_`` -> bool, ``np.integer`` -> int);
- a float that is not finite -> None (JSON has no NaN or infinity; ``json.dumps(allow_nan=False)``
  downstream refuses them rather than writing an invalid document);
- a complex number (a pole) -> ``{"re": ..., "im": ...}``, the shape the design report's poles have.

Anything else is returned as it is.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def jsonable(value: Any) -> Any:
    """``value`` with every part JSON can hold as it is, the rest converted as the module says."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return _finite(float(value))
    if isinstance(value, (complex, np.complexfloating)):
        return {"re": _finite(float(value.real)), "im": _finite(float(value.imag))}
    return value
