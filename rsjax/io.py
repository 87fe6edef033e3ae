"""Result files: strict JSON (NaN and inf written as null) and CSV, each written atomically
(a crash or an interrupt never leaves a half-written file), and reads that name the file.

    write_json(path, obj)            numpy scalars/arrays become numbers/lists
    write_csv(path, rows, header)    rows: dicts (header: their keys) or sequences
    read_json(path)                  ValueError "PATH: not valid JSON (...)" on a corrupt file
"""
from __future__ import annotations

import csv
import json
import math
import os

import numpy as np


def clean(obj):
    """A JSON-ready copy: numpy values as Python numbers/lists, tuples as lists, NaN/inf as None."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray) or (hasattr(obj, "shape") and hasattr(obj, "dtype")):
        return clean(np.asarray(obj).tolist())
    if isinstance(obj, np.generic):
        return clean(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _atomic(path, write, newline=None):
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w", newline=newline) as f:
        write(f)
    os.replace(tmp, path)


def write_json(path: str, obj, indent=1) -> None:
    text = json.dumps(clean(obj), indent=indent, allow_nan=False)
    _atomic(path, lambda f: f.write(text + "\n"))


def write_text(path: str, text: str) -> None:
    _atomic(path, lambda f: f.write(text))


def dumps_line(obj) -> str:
    """One strict-JSON line (for .jsonl files)."""
    return json.dumps(clean(obj), allow_nan=False)


def write_jsonl(path: str, rows) -> None:
    """A .jsonl file of ``rows``, replaced atomically."""
    text = "".join(dumps_line(r) + "\n" for r in rows)
    _atomic(path, lambda f: f.write(text))


def write_csv(path: str, rows, header=None) -> None:
    """Rows of dicts (``header`` defaults to the first row's keys) or of sequences (with ``header``)."""
    rows = list(rows)
    if header is None:
        header = list(rows[0]) if rows else []

    def write(f):
        w = csv.writer(f)
        w.writerow(header)
        for r in rows:
            w.writerow([r.get(h, "") for h in header] if isinstance(r, dict) else list(r))
    _atomic(path, write, newline="")


def read_json(path: str):
    """The JSON in ``path``; a missing or corrupt file raises an error naming it."""
    try:
        with open(path) as f:
            return json.load(f)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e.msg}: line {e.lineno} column {e.colno}); "
                         "the file is corrupt") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not valid JSON (not UTF-8 text); the file is corrupt") from None
