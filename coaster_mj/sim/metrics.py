"""What a recorded ride is measured by: the gravity run's energy bookkeeping, lift and brake
speeds (summary.json of ``simulate``)."""

from __future__ import annotations

import numpy as np

from coaster_mj.track.sections import SECTION_TYPES

# the ``section`` column of timeseries.parquet: index of the section type in track.SECTION_TYPES
SECTION_INDEX = {t: i for i, t in enumerate(SECTION_TYPES)}


def gravity_run_energy(table) -> dict:
    """Energy bookkeeping over the gravity run (rows of section 2) of a timeseries table: the
    change of mechanical energy, the work of friction + drag (+ control, zero there) and their
    relative mismatch |dE - W| / |W|."""
    sec = table["section"].to_numpy()
    idx = np.nonzero(sec == SECTION_INDEX["gravity"])[0]
    if len(idx) < 2:
        return {"delta_E_J": None, "work_nonconservative_J": None, "mismatch_rel": None}
    i0, i1 = idx[0], idx[-1]
    E = table["E_mech"].to_numpy()
    W = sum(table[f"W_{k}"].to_numpy() for k in ("rolling", "bearing", "drag", "control"))
    dE, dW = float(E[i1] - E[i0]), float(W[i1] - W[i0])
    ke_max = float(table["E_kin"].to_numpy()[i0:i1 + 1].max()) if "E_kin" in table.column_names else None
    return {"delta_E_J": dE, "work_nonconservative_J": dW,
            "mismatch_rel": abs(dE - dW) / abs(dW) if dW else None,
            # integration error |dE - W| against the largest kinetic energy of the run (datum-free)
            "drift_rel_of_max_kinetic": abs(dE - dW) / ke_max if ke_max else None}


def ride_metrics(table, sections) -> dict:
    """Lift speed and brake exit speed of a recorded ride."""
    sec = table["section"].to_numpy()
    v = table["v"].to_numpy()
    out = {}
    lift = np.nonzero(sec == SECTION_INDEX["lift"])[0]
    chain = next((float(s.params.get("chain_speed", 4.0)) for s in sections if s.type == "lift"), None)
    if len(lift) and chain:
        caught = lift[np.argmax(np.abs(v[lift] - chain) < 0.005 * chain)]   # chain has caught the car
        on = lift[lift >= caught]
        out.update(chain_speed_mps=chain, lift_speed_min_mps=float(v[on].min()), lift_speed_max_mps=float(v[on].max()),
                   lift_speed_max_dev_rel=float(np.max(np.abs(v[on] - chain)) / chain),
                   lift_catch_time_s=float(table["t"].to_numpy()[caught] - table["t"].to_numpy()[lift[0]]))
    brake = np.nonzero(sec == SECTION_INDEX["brake"])[0]
    if len(brake):
        out.update(brake_entry_speed_mps=float(v[brake[0]]), brake_exit_speed_mps=float(v[brake[-1]]))
    return out
