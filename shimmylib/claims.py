"""The paper's claims and their verdicts: a re-export of :mod:`shimmylib.replication`.

The concept modules are :mod:`shimmylib.replication.data` (the claims file, its loader),
:mod:`~shimmylib.replication.rules` (the verdict rules, stated in ``data/claims.toml``),
:mod:`~shimmylib.replication.checks` (the qualitative checks),
:mod:`~shimmylib.replication.study` (our numbers, cached) and
:mod:`~shimmylib.replication.scorecard` (evaluation, CSV, HTML). Everything they export is
available here under the old names.

Verdicts: ``reproduced``, ``explained`` (reproduced only by a documented reconstruction of
the paper's own procedure, :mod:`shimmylib.replication.procedures`), ``within_bound`` (only
for "less than X %" claims) and ``not_reproduced``. An exception while evaluating a claim is
a failure, never a verdict. Whether a gear is the paper's is decided by
:func:`shimmylib.replication.table_b2.is_paper_gear`, never by which file was loaded.
"""

from .replication.checks import CHECKS
from .replication.data import (
                               CLAIMS_FILE,
                               KINDS,
                               NOT_COMPARED,
                               SCORECARD_COLUMNS,
                               VERDICTS,
                               Claim,
                               Claims,
                               ClaimsFileError,
                               NotAClaim,
                               Setting,
                               load_claims,
)
from .replication.procedures import PROCEDURES
from .replication.rules import Verdict, relative_difference
from .replication.scorecard import (
                               assert_expected_verdicts,
                               evaluate,
                               expected_verdict_mismatches,
                               paper_setting,
                               read_scorecard,
                               scorecard,
                               studies_for_figure,
                               summary,
                               table_html,
                               value_tolerance,
                               verdict,
                               write_scorecard,
)
from .replication.study import Study, distinct_cycles, paper_procedure_frequency, prefetch, select_cycle

__all__ = [
    "CLAIMS_FILE", "VERDICTS", "NOT_COMPARED", "KINDS", "SCORECARD_COLUMNS", "CHECKS", "PROCEDURES",
    "ClaimsFileError", "Setting", "Claim", "NotAClaim", "Claims", "Verdict", "Study", "load_claims",
    "relative_difference", "value_tolerance", "verdict", "select_cycle", "distinct_cycles",
    "paper_procedure_frequency", "prefetch", "evaluate", "scorecard", "paper_setting", "studies_for_figure",
    "write_scorecard", "read_scorecard", "summary", "expected_verdict_mismatches", "assert_expected_verdicts",
    "table_html",
]
