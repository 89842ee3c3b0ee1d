"""The report's outline: its sections in the thesis's order, the stage directory each reads,
and the sections a ``pipeline --sweep`` run replaces by the sweep's."""

from __future__ import annotations

# Report sections in the thesis's order (§2.1 … §3.6, then fatigue — the analysis it prepared
# but did not make): (section, stage directory it reads, title, thesis reference).
ORDER = [
    ("track", "track", "Track", "§2.1, App. C–D"),
    ("model", "model", "Vehicle model", "§2.2–2.3, Tables 2.1–2.2"),
    ("ride", "ride", "Ride: velocity, gondola angle, friction and drag", "§2.4–2.6, Figs. 2.5–2.13"),
    ("accel", "accel", "Passenger accelerations (EN 13814)", "§2.7, Figs. 2.16–2.17, App. I"),
    ("loadcases", "loadcases", "Load validation and loadcases",
     "§2.8, §3.1, Figs. 2.18–2.22, 3.1–3.3, Tables 3.1, K.1–K.3"),
    ("static", "static", "Static analysis of the loadcases", "§3.3–3.4, Tables 3.2–3.3, M.1, eq. 3.4"),
    ("transient", "transient", "Full transient analysis", "§3.5, Fig. 3.6, Tables 3.4–3.6"),
    ("modal", "modal", "Modal analysis", "§3.6.1, Fig. 3.8"),
    ("msup", "transient", "Mode superposition and mode acceleration",
     "§3.6.2, Tables 3.7–3.8, O.1–O.2 (computed in the transient stage's call: shared factorisation, hot spot)"),
    ("fatigue", "fatigue", "Fatigue", "§5 (recommended, not made in the thesis)"),
    ("calibrated", "calibrated", "Beam calibrated to the thesis", "§3.3-3.6, Tables 3.3, M.1"),
    ("dynamics", "dynamics", "Dynamic amplification: compliant wheels on irregular rails",
     "§5 (wheel-rail contact and track irregularities, named as limitations)"),
    ("replay", "replay", "Replay recording", "rerun; OUT/ride.rrd"),
    ("flexible", "flexible", "Rigid against flexible chassis beam (coupled ride)",
     "§5 \"Modelling flexible bodies\" (recommended, not made in the thesis)"),
]
STAGE_NAMES = ["track", "model", "ride", "accel", "loadcases", "static", "modal", "transient", "fatigue", "calibrated",
               "dynamics", "replay", "flexible"]
# pipeline --sweep: the sweep's section in place of the configurations' model, rides,
# EN 13814 check and loadcases (and their replay); static, transient and fatigue read the sweep
SWEEP_SECTION = ("sweep", "sweep", "Operating-case sweep: worst cases and envelope loadcases",
                 "beyond the thesis's four configurations (§2.7.1)")
SWEEP_REPLACES = ("model", "ride", "accel", "loadcases", "dynamics", "replay")


def report_order(sweep: bool = False) -> list[tuple[str, str, str, str]]:
    """The sections of a run: the thesis's order, or with ``sweep`` the sweep's section in place
    of those it replaces."""
    if not sweep:
        return ORDER
    keep = [row for row in ORDER if row[1] not in SWEEP_REPLACES]
    return keep[:1] + [SWEEP_SECTION] + keep[1:]


def stage_names(sweep: bool = False) -> list[str]:
    return list(dict.fromkeys(row[1] for row in report_order(True))) if sweep else STAGE_NAMES
