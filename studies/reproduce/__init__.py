"""``auvoa reproduce``: regenerate every result of the paper's Sections 4.1-4.3 into docs.

Writes ``docs/reproduction/section-4-1.md``, ``section-4-3.md`` (Figs. 10, 13-15; Tables 10,
12, 14) and ``section-4-2.md`` (Tables 5-8, Figs. 11-12, from the tracking study), with the
paper's values beside ours, a verdict per claim, and the figures under
``docs/reproduction/img``. One documented parameter set per planner for every scenario
(``PLANNERS`` below; nothing is tuned per scenario). The planners act on tracked estimates.

``--quick`` runs fewer seeds for the noisy scenario (CI); the pages say how many were used.
"""

from studies.reproduce.main import main_reproduce
from studies.reproduce.runs import PLANNERS, TRACKER

__all__ = ["PLANNERS", "TRACKER", "main_reproduce"]
