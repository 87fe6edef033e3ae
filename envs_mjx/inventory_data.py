"""Demand data of the inventory-control task (docs/envs_tasks.md, Inventory control; envs_mjx/data/README.md).

The package ships the derived daily table of the UCI "Online Retail" data
(Chen, Sain and Guo 2012; the CRAN ``onlineretail`` 0.1.2 copy, CC0) as package
data of ``envs_mjx``, next to this module, so an installed rsjax needs no download:

    envs_mjx/data/online_retail_top55_daily.csv   305 trading days x 55 StockCodes (raw units sold per day)
    envs_mjx/data/online_retail_top55_items.csv   one row per StockCode, with its train/test split

Provenance: both are byte copies of the project's shared data files
``shared/data/online-retail/onlineretail_top55_*.csv`` (built there by
``build_daily.py``; not part of this repository), and a test checks their
sha256. The split is the file's: 50 training items, 5 held-out
test items (22907, 20712, 21232, 22629, 21977: every 11th by mean demand).

Normalisation and spikes (our decisions; the paper leaves them open):

- **Unit.** Each item's demand is divided by that item's mean daily demand over
  all 305 days (``DemandData.scale``, raw items per unit), so one normalised
  unit is one average day of that item and every item, train or test, has mean
  ~1. Items differ 30x in volume (6.4 to 187 a day); without this a single order
  scale in [0, 4] could not fit them all. Quantities are continuous.
- **Spikes.** Kept: the default ``cap`` is infinite, so normalised demand is
  raw / scale exactly; the data's wholesale spikes reach 51.6 average days
  (train; 33.4 in the held-out items; 0.38% of the days exceed 10), and Fig. 6
  of the paper is about how a policy answers them. A finite ``cap`` clips them
  (an option, not the default); it is also the upper bound of the context entries.

Errors: a missing file raises ``FileNotFoundError`` naming the path; anything
malformed (header, a non-numeric or negative or non-finite value, a ragged row,
dates not increasing, a split label other than train/test, items that differ
between the two files, an item with no demand) raises ``DemandDataError``
naming the file, the row and the column.
"""
from __future__ import annotations

import csv
import dataclasses
import math
import os
from typing import Optional, Tuple

import numpy as np

DAILY_FILE = "online_retail_top55_daily.csv"
ITEMS_FILE = "online_retail_top55_items.csv"
DEFAULT_CAP = float("inf")     # no cap: spikes survive normalisation (docstring)


class DemandDataError(ValueError):
    """A demand data file exists but is malformed; the message names file, row and column."""


def package_data_dir() -> str:
    """The folder of the CSVs shipped inside the installed ``envs_mjx`` package (``envs_mjx/data``)."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "data")


@dataclasses.dataclass(frozen=True)
class DemandData:
    """The demand table, normalised (and capped if ``cap`` is finite).

    codes: the StockCodes in file order; dates: ISO dates (length T).
    raw: (N, T) raw daily units; scale: (N,) raw units per normalised unit (item mean);
    demand: (N, T) float32 normalised demand min(raw / scale, cap);
    train_idx / test_idx: row indices of the split; cap: the cap used.
    """

    codes: Tuple[str, ...]
    dates: Tuple[str, ...]
    raw: np.ndarray
    scale: np.ndarray
    demand: np.ndarray
    train_idx: np.ndarray
    test_idx: np.ndarray
    cap: float

    @property
    def train(self) -> np.ndarray:
        return self.demand[self.train_idx]

    @property
    def test(self) -> np.ndarray:
        return self.demand[self.test_idx]

    @property
    def train_codes(self) -> Tuple[str, ...]:
        return tuple(self.codes[i] for i in self.train_idx)

    @property
    def test_codes(self) -> Tuple[str, ...]:
        return tuple(self.codes[i] for i in self.test_idx)

    @property
    def num_days(self) -> int:
        return int(self.demand.shape[1])


def _read_csv(path: str):
    if not os.path.isfile(path):
        raise FileNotFoundError(
            f"inventory demand data file not found: {path} (the envs_mjx package ships it in envs_mjx/data/; "
            f"reinstall rsjax, or pass data_dir= a folder holding {DAILY_FILE} and {ITEMS_FILE})")
    with open(path, newline="", encoding="utf-8") as f:
        rows = [r for r in csv.reader(f) if r]
    if not rows:
        raise DemandDataError(f"{path}: the file is empty")
    return rows


def _number(path, row, col, name, text) -> float:
    try:
        v = float(text)
    except ValueError:
        raise DemandDataError(f"{path}: row {row}, column {col} ({name!r}): {text!r} is not a number") from None
    if not math.isfinite(v) or v < 0:
        raise DemandDataError(f"{path}: row {row}, column {col} ({name!r}): demand must be a finite number "
                              f">= 0, got {text!r}")
    return v


def _read_daily(path: str):
    rows = _read_csv(path)
    header = [h.strip() for h in rows[0]]
    if header[0] != "date" or len(header) < 2:
        raise DemandDataError(f"{path}: the header must be 'date,<StockCode>,...', got {','.join(header[:4])!r}")
    codes = header[1:]
    if len(set(codes)) != len(codes):
        raise DemandDataError(f"{path}: duplicate StockCode columns in the header")
    dates, values = [], []
    for i, r in enumerate(rows[1:], start=2):           # row numbers as a spreadsheet shows them
        if len(r) != len(header):
            raise DemandDataError(f"{path}: row {i} has {len(r)} fields, the header has {len(header)}")
        dates.append(r[0].strip())
        values.append([_number(path, i, j + 2, codes[j], x) for j, x in enumerate(r[1:])])
    if not values:
        raise DemandDataError(f"{path}: no data rows")
    for i in range(1, len(dates)):
        if not dates[i] > dates[i - 1]:
            raise DemandDataError(f"{path}: row {i + 2}: dates must increase, got {dates[i - 1]!r} then {dates[i]!r}")
    return codes, dates, np.asarray(values, np.float64).T


def _read_split(path: str, codes):
    rows = _read_csv(path)
    header = [h.strip() for h in rows[0]]
    for need in ("StockCode", "split"):
        if need not in header:
            raise DemandDataError(f"{path}: missing column {need!r} (header: {','.join(header)})")
    ci, si = header.index("StockCode"), header.index("split")
    split = {}
    for i, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise DemandDataError(f"{path}: row {i} has {len(r)} fields, the header has {len(header)}")
        label = r[si].strip()
        if label not in ("train", "test"):
            raise DemandDataError(f"{path}: row {i}, column 'split': must be 'train' or 'test', got {label!r}")
        split[r[ci].strip()] = label
    if set(split) != set(codes):
        missing = sorted(set(codes) - set(split))[:5]
        extra = sorted(set(split) - set(codes))[:5]
        raise DemandDataError(f"{path}: its StockCodes differ from the daily table's "
                              f"(not in the items file: {missing}; not in the daily table: {extra})")
    train = np.asarray([j for j, c in enumerate(codes) if split[c] == "train"], np.int32)
    test = np.asarray([j for j, c in enumerate(codes) if split[c] == "test"], np.int32)
    if len(train) == 0 or len(test) == 0:
        raise DemandDataError(f"{path}: needs at least one train and one test item "
                              f"(got {len(train)} train, {len(test)} test)")
    return train, test


def load_demand(data_dir: Optional[str] = None, cap: float = DEFAULT_CAP) -> DemandData:
    """Read, check, normalise and cap the demand table (see the module docstring).

    ``data_dir`` defaults to the package's own ``envs_mjx/data``.
    """
    if not cap > 0:
        raise ValueError(f"cap must be > 0, got {cap!r}")
    data_dir = data_dir or package_data_dir()
    daily_path = os.path.join(data_dir, DAILY_FILE)
    codes, dates, raw = _read_daily(daily_path)
    train_idx, test_idx = _read_split(os.path.join(data_dir, ITEMS_FILE), codes)
    scale = raw.mean(axis=1)
    if np.any(scale <= 0):
        bad = [codes[j] for j in np.nonzero(scale <= 0)[0]][:5]
        raise DemandDataError(f"{daily_path}: items with no demand on any day cannot be normalised: {bad}")
    demand = np.minimum(raw / scale[:, None], cap).astype(np.float32)
    return DemandData(codes=tuple(codes), dates=tuple(dates), raw=raw, scale=scale, demand=demand,
                      train_idx=train_idx, test_idx=test_idx, cap=float(cap))
