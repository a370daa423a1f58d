"""The errors of a configuration, below every module that raises them (``maglev.config``, ``maglev.law``,
``maglev.lawbuild``): users import them where they always did, ``maglev.ConfigError``,
``maglev.config.ConfigError`` and ``maglev.law.LawError``."""

from __future__ import annotations


class ConfigError(ValueError):
    """A configuration could not be built; ``str(err)`` is one line per problem, naming the field.

    ``problems_pt`` holds the same lines in Portuguese where they were written so (a control law's
    refusals), else None.
    """

    def __init__(self, problems: list[str], problems_pt: list[str] | None = None):
        self.problems = problems
        self.problems_pt = problems_pt
        super().__init__("; ".join(problems))


class LawError(ConfigError):
    """A law was refused: ``problems`` in English, ``problems_pt`` the same lines in Portuguese.

    It is a :class:`ConfigError` of the field ``law.source``: whoever reports a bad configuration reports
    it, in the student's language where ``problems_pt`` is read.
    """

    def __init__(self, problems: list[str], problems_pt: list[str]):
        super().__init__(problems, problems_pt)
