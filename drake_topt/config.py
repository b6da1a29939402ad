"""Deprecated: the problem file's schema and loader live in :mod:`drake_topt.problem_file`."""

from drake_topt._deprecation import warn_deprecated
from drake_topt.problem_file import *  # noqa: F401,F403
from drake_topt.problem_file import __all__  # noqa: F401

warn_deprecated("drake_topt.config is deprecated; import drake_topt.problem_file (the same "
                "names) instead.", date="2027-06-01")
