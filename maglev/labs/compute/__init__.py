"""Expected answers and reproduced figures, computed from a worksheet's reference configuration.

Nothing in a worksheet file is ever executed. An answer names one source, resolved here:

``design``       a path into :func:`maglev.design_report` (``gains.inner.kp``, ``figures.inner_max_abs_z``);
``paper_check``  an entry of the source's paper check by its quantity name (``computed``/``paper``/``agrees``);
``simulate``     a metric of :func:`maglev.simulate` (``P_ei``, ``contacts``, ``step.overshoot``) or a
                 whitelisted statistic of one recorded signal, ``std(x)``, ``dominant_frequency(c)``;
``compute``      a named computation of :data:`COMPUTATIONS` (plain Python, :mod:`.computations`) with
                 keyword ``args`` that are numbers, text or booleans.

Figures and tables of the sources that a step can show beside the student's run are the functions
of :data:`REPRODUCTIONS`. Designs and runs are cached by their configuration, so a worksheet whose
questions share a configuration designs/simulates it once.

The package by job: :mod:`.sources` (the four sources, the caches), :mod:`.computations` (the
registry and the shared computations; those of one worksheet each in a module of its own, registered
below), :mod:`.answers` (one specification evaluated), :mod:`.reproductions` (figures and tables).
"""

from maglev.labs.compute.answers import config_with, evaluate
from maglev.labs.compute.computations import COMPUTATION_DOCS, COMPUTATIONS, computation
# the computations of single worksheets, in modules of their own (each imports the registry of .computations,
# never the other way): importing them registers them
from maglev.labs.compute import digital_effects as _digital_effects  # noqa: F401 - pabst-4b
from maglev.labs.compute import elias_extra as _elias_extra  # noqa: F401 - elias-2016-fuzzy
from maglev.labs.compute import specht_extra as _specht_extra  # noqa: F401 - specht-2025-estados
from maglev.labs.compute import zdomain as _zdomain  # noqa: F401 - pabst-5b
from maglev.labs.compute.reproductions import REPRODUCTION_TITLES, REPRODUCTIONS, reproduce, reproduction
from maglev.labs.compute.sources import (AnswerError, cached_design, cached_simulate, clear_caches, design_value,
                                         paper_entries, paper_value, resolve_path, run_value, simulate_value)

__all__ = ["AnswerError", "COMPUTATIONS", "COMPUTATION_DOCS", "REPRODUCTIONS", "REPRODUCTION_TITLES", "cached_design",
           "cached_simulate", "clear_caches", "computation", "config_with", "design_value", "evaluate",
           "paper_entries", "paper_value", "reproduce", "reproduction", "resolve_path", "run_value", "simulate_value"]
