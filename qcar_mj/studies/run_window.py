"""Why a single run's numbers differ from reproduce's tables: the one sentence that says so.

``qcar-mj run paper-1`` lasts the scenario file's ``duration_s`` (5 s for paper-1 and
paper-2), while ``qcar-mj reproduce`` runs every scenario for its window
(`qcar_mj.studies.reproduce.WINDOW_S`, 10 s): the run's ISE, ITAE, ... then differ from
the tables with no word why (issue 18). `duration_note` is that word, written the same
in the run's text output, its ``--json`` output (``duration_note``) and its recording
(the metrics document and a status entry); None for a run whose numbers are those of the
tables' window, or for a scenario reproduce does not tabulate.
"""

from __future__ import annotations

from qcar_mj.scenarios import PAPER_SCENARIOS, Scenario
from qcar_mj.studies.reproduce import SHORT_WINDOW_S, UNCERTAIN_SUFFIX, WINDOW_S

__all__ = ["duration_note", "tabulated_scenarios"]


def tabulated_scenarios() -> tuple[str, ...]:
    """The scenarios of reproduce's Tables 1–2: the paper's and their uncertain variants."""
    return (*PAPER_SCENARIOS, *(s + UNCERTAIN_SUFFIX for s in PAPER_SCENARIOS))


def duration_note(scenario: Scenario) -> str | None:
    """The sentence stating how a run of ``scenario`` differs from reproduce's tables, or
    None when it does not (a scenario reproduce does not run, or one that lasts its
    window with the whole run as the metrics window)."""
    name = scenario.name
    duration = float(scenario.settings.duration_s)
    window = scenario.metrics_window_s
    if name not in tabulated_scenarios() or (duration == WINDOW_S and window is None):
        return None
    lasts = f"This run lasts {duration:g} s (the scenario file's duration_s)"
    if window is not None:
        lasts += f", its metrics over {window[0]:g}–{window[1]:g} s"
    note = (f"{lasts}; `qcar-mj reproduce` runs {name} for {WINDOW_S:g} s, so the numbers "
            f"of its Tables 1–2 differ from these")  # fmt: skip
    if window is None and duration == SHORT_WINDOW_S:
        note += f" (its {SHORT_WINDOW_S:g} s table is over the first {SHORT_WINDOW_S:g} s of " \
                "those runs, as these are)"
    return note + "."
