"""Reading a train ride's results directory (docs/outputs.md): ``RUN_DIR/summary.json`` (n_cars,
car_dirs, configurations with their patterns) and ``RUN_DIR/car_K/``, each a single car's ride
directory, car 1 the lead car. These helpers find the cars and their patterns, so a reader
never guesses the layout; a single car's directory has no ``car_dirs`` (:func:`is_train_ride`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from coaster_mj.contract import FILE
from coaster_mj.errors import CoasterError

CAR_DIRS = "car_dirs"     # the key of the train's summary.json that lists its cars


def _summary(run_dir: Path) -> dict[str, Any] | None:
    path = run_dir / FILE
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, json.JSONDecodeError) as exc:
        raise CoasterError(f"{path}: unreadable: {exc}") from None
    return data if isinstance(data, dict) else None


def is_train_ride(run_dir: str | Path) -> bool:
    """Whether ``run_dir`` is a train's ride directory (its summary.json lists ``car_dirs``)."""
    data = _summary(Path(run_dir))
    return data is not None and CAR_DIRS in data


def train_cars(run_dir: str | Path) -> dict[str, Path]:
    """``{"car_1": RUN_DIR/car_1, ...}`` in train order (lead car first), each checked to exist."""
    run_dir = Path(run_dir)
    data = _summary(run_dir)
    path = run_dir / FILE
    if data is None or CAR_DIRS not in data:
        raise CoasterError(f"{path}: not a train ride (no field {CAR_DIRS!r})")
    names = data[CAR_DIRS]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise CoasterError(f"{path}: field {CAR_DIRS!r} must be a non-empty list of directory names")
    n_cars = data.get("n_cars")
    if n_cars is not None and n_cars != len(names):
        raise CoasterError(f"{path}: n_cars = {n_cars} but {CAR_DIRS} lists {len(names)} cars")
    cars = {}
    for i, name in enumerate(names):
        d = run_dir / name
        if not d.is_dir():
            raise CoasterError(f"{path}: {CAR_DIRS}[{i}] = {name!r}: no such directory {d}")
        cars[Path(name).name] = d
    return cars


def train_patterns(run_dir: str | Path) -> dict[str, str]:
    """The occupancy pattern of each configuration, ``{"config_1": "1111-1100-...", ...}`` (one
    4-character group per car, car 1 first; character k: seat k occupied); {} if not stated."""
    data = _summary(Path(run_dir)) or {}
    cfgs = data.get("configurations") or {}
    return {k: str(v["pattern"]) for k, v in cfgs.items() if isinstance(v, dict) and "pattern" in v}


# the joints a train's engineer compares car by car: the gondola's pivot (thesis §2.8, the load
# the loadcases are built from) and the drawbars (on the car's beam, beam frame)
FORCE_JOINTS = ("pivot", "coupling_front", "coupling_rear")


def force_maxima(car_dir: str | Path) -> dict[str, dict[str, Any]]:
    """Largest resultant force |F| [N] of each joint of :data:`FORCE_JOINTS` over every
    configuration of one car's ride directory, and where: ``{"pivot": {"max_n", "config", "t"}}``;
    a joint without columns (a single car's drawbars, the lead car's front) is left out."""
    # loaded on use: the CLI imports this module at start-up (coaster-mj accel, replay)
    import numpy as np
    import pyarrow.parquet as pq

    out: dict[str, dict[str, Any]] = {}
    for cdir in sorted(Path(car_dir).glob("config_*"), key=lambda d: (len(d.name), d.name)):
        path = cdir / "timeseries.parquet"
        if not path.is_file():
            continue
        names = set(pq.read_schema(path).names)
        joints = [j for j in FORCE_JOINTS if {f"{j}_F{c}" for c in "xyz"} <= names]
        table = pq.read_table(path, columns=["t", *(f"{j}_F{c}" for j in joints for c in "xyz")])
        t = table.column("t").to_numpy()
        for j in joints:
            f = np.sqrt(sum(table.column(f"{j}_F{c}").to_numpy() ** 2 for c in "xyz"))
            i = int(np.argmax(f))
            if j not in out or f[i] > out[j]["max_n"]:
                out[j] = {"max_n": float(f[i]), "config": cdir.name, "t": float(t[i])}
    return out
