"""Reading a train ride's results directory (issue 17; the train contract of the ride):

    RUN_DIR/summary.json     n_cars, car_dirs ["car_1", ...], configurations {config_N: {pattern, ...}}
    RUN_DIR/car_K/           a complete single-car ride directory (config_N/timeseries.parquet, ...)

Car 1 is the lead car (front of the train). Every stage after the ride runs on ``RUN_DIR/car_K``
as it runs on a single car's ride directory; these helpers only find the cars and their
patterns, so a reader never guesses the layout. A single car's ride directory has no
``car_dirs``: :func:`is_train_ride` is False for it and nothing of it is read differently.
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
