"""The reproduction as text: Tables 1-2 beside the paper's, the claims, the Lyapunov audit
(Markdown) and the ``--json`` object.

Every table that sets our Table 1 and 2 values beside the paper's is made by one builder,
`ours_paper_table`, from rows of `ours_paper_rows`: the terminal's and ``report.md``'s
tables (`format_tables`), the recording's summary document (`tables_markdown`), the short
window's table (`short_window_table`) and our values divided by the paper's
(`ratio_table`). The values are the criteria of `qcar_mj.studies.reproduce.CRITERIA`:
ISE (m²s), ITSE (m²s²), IAE (m s) and ITAE (m s²) of the suspension and tyre deflections;
the paper's are `qcar_mj.studies.reproduce.PAPER_TABLES`. Readers: the command line
(terminal, recording documents, ``--json``) and `qcar_mj.studies.report` (``report.md``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence

from qcar_mj.analysis.lyapunov import LyapunovAudit
from qcar_mj.studies import ranges as rng
from qcar_mj.studies.reproduce import (
    CONTROLLERS,
    CRITERIA,
    DEFLECTIONS,
    PAPER_TABLES,
    UNCERTAIN_SUFFIX,
    Claim,
    Reproduction,
    delay_effect,
    short_tables,
    window_bounds,
)

__all__ = [
    "TABLE_NUMBERS",
    "TableRow",
    "as_json",
    "audit_markdown",
    "claims_markdown",
    "format_claims",
    "format_claims_side_by_side",
    "format_tables",
    "ours_and_paper",
    "ours_over_paper",
    "ours_paper_rows",
    "ours_paper_table",
    "ranges_json",
    "ratio_table",
    "short_window_table",
    "tables_markdown",
]

#: The paper's table number of each deflection.
TABLE_NUMBERS = {"suspension": 1, "tyre": 2}


# ------------------------------------------------------------- ours beside the paper's


@dataclasses.dataclass(frozen=True)
class TableRow:
    """One row of a table of ours beside the paper's.

    Attributes
    ----------
    lead
        the cells before the criteria (run, controller, scenario, ...).
    ours
        criterion (``"ise"``, ...) -> our value (m²s, m²s², m s, m s²).
    paper
        the paper's (ISE, ITSE, IAE, ITAE) in the same units, or None where it
        prints none.
    trail
        the cells after the criteria (the verdict, ...).
    """

    lead: tuple[str, ...]
    ours: Mapping[str, float]
    paper: tuple[float, ...] | None
    trail: tuple[str, ...] = ()


def ours_and_paper(ours: float, paper: float | None) -> str:
    """"ours / paper's" (3 significant digits each), or ours alone."""
    return f"{ours:.3g}" + ("" if paper is None else f" / {paper:.3g}")


def ours_over_paper(ours: float, paper: float | None) -> str:
    """Ours divided by the paper's (3 significant digits, "×")."""
    return f"{ours / paper:.3g}×"


def ours_paper_rows(
    tables: Mapping[str, Mapping[str, Mapping[str, Mapping[str, float]]]],
    deflection: str,
    runs: Iterable[tuple[str, str]],
) -> Iterator[tuple[str, str, Mapping[str, float], tuple[float, ...] | None]]:
    """(scenario, controller, ours, the paper's or None) of each run in ``runs`` that
    ``tables`` (``{deflection: {scenario: {controller: {criterion: value}}}}``) has."""
    for scenario, controller in runs:
        ours = tables[deflection].get(scenario, {}).get(controller)
        if ours is not None:
            yield scenario, controller, ours, PAPER_TABLES[deflection].get((controller, scenario))


def ours_paper_table(
    lead: Sequence[str],
    rows: Iterable[TableRow],
    trail: Sequence[str] = (),
    cell: Callable[[float, float | None], str] = ours_and_paper,
) -> list[str]:
    """The Markdown lines of a table: the ``lead`` columns, one column per criterion
    (ISE, ITSE, IAE, ITAE) whose cells are ``cell(ours, paper's or None)``, then the
    ``trail`` columns. Every table of ours beside the paper's is made here."""
    names = [*lead, *(c.upper() for c in CRITERIA), *trail]
    lines = ["| " + " | ".join(names) + " |", "|" + "---|" * len(names)]
    for row in rows:
        cells = [cell(row.ours[c], None if row.paper is None else row.paper[i])
                 for i, c in enumerate(CRITERIA)]  # fmt: skip
        lines.append("| " + " | ".join([*row.lead, *cells, *row.trail]) + " |")
    return lines


def format_tables(reproduction: Reproduction) -> str:
    """Tables 1 and 2 in the paper's layout, ours beside the paper's (Markdown): the
    terminal's and ``report.md``'s."""
    tables = reproduction.tables()
    runs = [(s, c) for c in reproduction.controllers for s in reproduction.scenarios]
    blocks = []
    for deflection in DEFLECTIONS:
        rows = (TableRow((controller, scenario), ours, paper,
                         (reproduction.outcomes[(scenario, controller)].verdict.word,))
                for scenario, controller, ours, paper
                in ours_paper_rows(tables, deflection, runs))  # fmt: skip
        lines = [
            f"**Table {TABLE_NUMBERS[deflection]}. Error values for {deflection} deflection** "
            "(ours / paper; units m²s, m²s², m s, m s²)",
            "",
            *ours_paper_table(("controller", "scenario"), rows, ("status",)),
        ]
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks)


def tables_markdown(reproduction: Reproduction) -> str:
    """Our Tables 1 and 2 beside the paper's, narrow enough for a half-width view (the
    recording's summary document): one row per scenario and controller, each cell
    "ours / paper's" (3 digits); every heading states the metrics window."""
    tables = reproduction.tables()
    runs = [(s, c) for s in reproduction.scenarios for c in reproduction.controllers]
    lines = [
        f"# Tables 1 and 2: ours / the paper's ({reproduction.window_s:g} s window)",
        "",
        "ISE (m²s), ITSE (m²s²), IAE (m s), ITAE (m s²); the paper prints only the SMC "
        "and H∞ rows. Verdict: the run's (kept stability, growing, unbounded, diverged).",
    ]
    for deflection in DEFLECTIONS:
        rows = (TableRow((f"{scenario} {controller}",
                          reproduction.outcomes[(scenario, controller)].verdict.word),
                         ours, paper)
                for scenario, controller, ours, paper
                in ours_paper_rows(tables, deflection, runs))  # fmt: skip
        lines += [
            "",
            f"## Table {TABLE_NUMBERS[deflection]}: {deflection} deflection, "
            f"{reproduction.window_s:g} s window",
            "",
            *ours_paper_table(("run", "verdict"), rows),
        ]
    return "\n".join(lines) + "\n"


def short_window_table(reproduction: Reproduction) -> list[str]:
    """Tables 1 and 2 over the short window, ours / the paper's, in one table (the
    uncertain scenarios left out)."""
    tables = short_tables(reproduction)
    rows = []
    for deflection in DEFLECTIONS:
        runs = [(s, c) for s, by in tables[deflection].items() for c in by
                if not s.endswith(UNCERTAIN_SUFFIX)]  # fmt: skip
        rows += [TableRow((str(TABLE_NUMBERS[deflection]), controller, scenario), ours, paper)
                 for scenario, controller, ours, paper
                 in ours_paper_rows(tables, deflection, runs)]  # fmt: skip
    return ours_paper_table(("table", "controller", "scenario"), rows)


def ratio_table(reproduction: Reproduction) -> list[str]:
    """Ours divided by the paper's, per table cell the paper prints."""
    tables = reproduction.tables()
    rows = []
    for deflection in DEFLECTIONS:
        runs = [(s, c) for c, s in PAPER_TABLES[deflection]]
        rows += [TableRow((f"{TABLE_NUMBERS[deflection]} ({deflection})", controller,
                           scenario), ours, paper)
                 for scenario, controller, ours, paper
                 in ours_paper_rows(tables, deflection, runs)]  # fmt: skip
    return ours_paper_table(("table", "controller", "scenario"), rows, cell=ours_over_paper)


# ------------------------------------------------------------------ claims and audit


def claims_markdown(claims: Sequence[Claim]) -> str:
    """The claims as a list (the evidence is too long for table cells), and where the
    recording shows them."""
    from qcar_mj.recording.layout import evidence_tab  # only for the recording

    lines = [
        "# The paper's claims",
        "",
        "Seen in the recording: each scenario's tab (the paper's four figures, every "
        f"controller on the same axes) and its tab “{evidence_tab('<scenario>')}” (the "
        "first and last 2 s, the road, h(t), the SMC's V(t), switches α and z1..z4).",
        "",
    ]
    marks = {"held": "✔ held", "partly held": "◐ partly held"}
    for claim in claims:
        lines += [f"### {marks.get(claim.verdict, '✘ NOT held')}: {claim.text}", ""]
        if claim.range:
            flips = " — **the verdict flips within these ranges**" if claim.flips else ""
            lines += [f"Over the choices that matter: {claim.range}{flips}", ""]
        lines += [claim.evidence, ""]
    return "\n".join(lines)


def _verdict_cell(claim: Claim) -> str:
    """A claim's verdict as a table cell ("NOT held" in capitals)."""
    return {"held": "held", "not held": "NOT held", "partly held": "partly held"}.get(
        claim.verdict, claim.verdict)


def format_claims(claims: Sequence[Claim]) -> str:
    """The claims table: verdict on the documented design, its range, evidence."""
    with_range = any(c.range for c in claims)
    if not with_range:
        lines = ["| claim | held | evidence |", "|---|---|---|"]
        for claim in claims:
            lines.append(f"| {claim.text} | {_verdict_cell(claim)} | {claim.evidence} |")
        return "\n".join(lines)
    lines = [
        "| claim | verdict (documented design) | flips within the ranges? | range of the verdict "
        "| evidence (documented design) |",
        "|---|---|---|---|---|",
    ]
    for claim in claims:
        flips = {True: "**yes**", False: "no", None: "—"}[claim.flips]
        lines.append(f"| {claim.text} | {_verdict_cell(claim)} | {flips} | {claim.range or '—'} "
                     f"| {claim.evidence} |")  # fmt: skip
    return "\n".join(lines)


def format_claims_side_by_side(columns: Mapping[str, Sequence[Claim]]) -> str:
    """One row per claim key, one verdict column per set of claims."""
    keys = list(dict.fromkeys(c.key for claims in columns.values() for c in claims))
    by = {name: {c.key: c for c in claims} for name, claims in columns.items()}
    lines = ["| claim | " + " | ".join(columns) + " |", "|---|" + "---|" * len(columns)]
    for key in keys:
        cells = [_verdict_cell(by[n][key]) if key in by[n] else "—" for n in columns]
        lines.append(f"| `{key}` | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def audit_markdown(audits: Mapping[str, LyapunovAudit]) -> str:
    """Condition (14) per scenario: k_i against max |ω_i|, V at the end, T_r."""
    lines = [
        "# Lyapunov audit of the sliding-mode controller (eq. (6)-(22))",
        "",
        "Condition (14) needs k_i > max |ω_i| for every i (ω_i of eq. (8), from the "
        "true plant signals).",
    ]
    from qcar_mj.recording.layout import evidence_tab  # only for the recording

    for scenario, a in audits.items():
        lines += [
            "",
            f"## {scenario}",
            "",
            f"V(t), the switches α and z1..z4: tab “{evidence_tab(scenario)}”.",
            "",
            "| i | k_i | max abs ω_i | holds |",
            "|---|---|---|---|",
        ]
        for c in a.checks:
            lines.append(
                f"| {c.index} | {c.gain:g} | {c.max_abs:.3g} | {'yes' if c.holds else 'NO'} |"
            )
        if a.structural is not None:
            b = a.structural
            lines += [
                "",
                f"(14) cannot hold for any gains: w_2 >= (m_u/m_s) k_4 = {b.w2_lower:.3g} "
                f"(measured max |u_2/m_s| {b.u2_over_ms_max:.3g}), w_4 >= (m_s/m_u) k_2 = "
                f"{b.w4_lower:.3g} (measured max |u_1/m_u| {b.u1_over_mu_max:.3g}).",
            ]
        settle = "never" if a.settle_time_s is None else f"from {a.settle_time_s:.3g} s"
        bound = a.reaching_bound
        lines += [
            "",
            f"V: final {float(a.V[-1]):.3g}, below {a.v_threshold:g} {settle}; "
            f"T_r of eq. (22): "
            + (f"{bound.time_s:.3g} s" if bound.time_s is not None else "undefined"),
        ]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------- --json


def as_json(reproduction: Reproduction) -> dict:
    """The ``--json`` object: ``tables``, ``paper_tables``, ``claims``, ``runs`` and the
    rest of the study (windows in s; criteria in m²s, m²s², m s, m s²)."""
    return {
        "tables": reproduction.tables(),
        "paper_tables": {
            d: {f"{c}/{s}": dict(zip(CRITERIA, v, strict=True)) for (c, s), v in t.items()}
            for d, t in PAPER_TABLES.items()
        },
        "claims": [c.as_json() for c in reproduction.claims],
        "runs": [o.as_json() for o in reproduction.outcomes.values()],
        "lyapunov": {s: a.as_json() for s, a in reproduction.audits.items()},
        "window_s": reproduction.window_s,
        "window_bounds_from_paper": window_bounds(),
        "short_window_s": reproduction.short_window_s,
        "tables_short_window": short_tables(reproduction),
        "claims_short_window": [c.as_json() for c in reproduction.short_claims],
        "claims_z4_zu_sign_minus_1": [c.as_json() for c in reproduction.z4_claims],
        "smc_variants_lyapunov": {label: {s: a.as_json() for s, a in audits.items()}
                                  for label, audits in reproduction.variant_audits.items()},
        "claims_parameter_set_b": [c.as_json() for c in reproduction.set_b_claims],
        "parameter_set_b": {"values": rng.PARAMETER_SET_B, "source": rng.PARAMETER_SET_B_SOURCE},
        "ranges": None if reproduction.ranges is None else ranges_json(reproduction),
        "hinf_variants": list(reproduction.hinf_variants),
        "notes": list(reproduction.notes),
        "unilateral_tyre": [c.as_json() for c in reproduction.tyre_comparisons],
    }  # fmt: skip


def ranges_json(reproduction: Reproduction) -> dict:
    """The ``ranges`` entry of the ``--json`` object: the range sweeps' settings, each H∞
    variant's delay margin (s) and claims, the delay's effect (relative changes,
    dimensionless; constant delays keyed by their value in s) and each controller's
    spread over the uncertainty grid."""
    runs = reproduction.ranges
    scenarios = [s for s in reproduction.scenarios if not s.endswith(UNCERTAIN_SUFFIX)]
    effect = delay_effect(runs)
    return {
        "settings": dataclasses.asdict(runs.settings),
        "hinf_variants": reproduction.hinf_variant_rows(),
        "delay_effect": {"noise_floor": effect["noise_floor"],
                         "constant_delay": {f"{h:g}": v for h, v in
                                            effect["constant_delay"].items()}},
        "uncertainty_spread": {s: rng.spread_table(runs.uncertain[s], CONTROLLERS)
                               for s in scenarios},
    }
