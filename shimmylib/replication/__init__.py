"""The replication of Gordon (2002): verdict rules, the paper's Table B2, quotes, hypotheses.

Modules
-------
rules
    The verdict rules (stated once, with their reasons, in ``data/claims.toml``).
table_b2
    The paper's printed Table B2 and the test "is this the paper's gear?".
quotes
    Verbatim checks of text attributed to the paper.
procedures
    Documented reconstructions of the paper's own procedures (verdict ``explained``).
hypotheses
    Hypotheses for the discrepancies not explained, each computed and tabulated.
assertions
    The value assertions the notebooks display and run.

:mod:`shimmylib.claims` (the claims data, the checks, the studies and the scorecard) uses them.
"""
