"""Checkpoints of a run: written at the end of every completed orbit, resumed bit for bit.

``<run>/checkpoint/`` holds the serialized FMU state of each unit (``<unit>.fmustate``:
fmi2GetFMUstate + fmi2SerializeFMUstate, in the units' data-only state format, docs/build.md) and
``master.json``: the checkpoint version, the scenario's name and the run plan's fingerprint, the
step counter, the time series' columns, the units' last outputs and what
each unit's run-time hooks decided and saw (:data:`master.engine.hooks.HOOKS_STATE`).  Nothing in it is
code: the JSON is checked field by field against :data:`MASTER_STATE` (names and types) before
anything is used, and each unit reads its own state and refuses one that is not its own.  A
resumed run restores them and continues; the time series comes out byte for byte the same as an
uninterrupted run's.  Floats are written as Python's json module writes them (the shortest text
that reads back to the same bits; NaN, Infinity and -Infinity as those words).
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fmu_support.state_format import INT, NUMBER, STR, Keys, Named, Seq, StateRefused
from master.experiment.connections import UNIT_ORDER
from master.engine.hooks import HOOKS_STATE
from master.experiment.plan import RunPlan
from master.experiment.schema import STEP_S
from master.results.timeseries import SERIES_DIR, SeriesError, read_time_series

CHECKPOINT_DIR = "checkpoint"
CHECKPOINT_VERSION = 6
"""The layout of the checkpoints this master writes and reads (master.json and the units' data-only
states); a checkpoint of any other version is refused."""
MASTER_FILE = "master.json"

MASTER_STATE = Keys({
    "version": INT,
    "scenario": STR,
    "fingerprint": STR,
    "k_next": INT,
    "columns": Seq(STR),
    "latest": Keys({name: Named(NUMBER) for name in UNIT_ORDER}),
    "hooks": HOOKS_STATE,
})
"""What ``master.json`` holds, field by field (an Integer or Boolean output as an int, a Real as a float)."""


class CheckpointError(ValueError):
    """A checkpoint cannot be resumed (missing, another scenario, another version)."""


@dataclass(frozen=True)
class Checkpoint:
    """What a checkpoint holds: the master's state (:data:`MASTER_STATE`, checked), each unit's
    serialized FMU state, and the time series' rows up to it (floats, one column per name of ``columns``)."""

    master: dict[str, Any]
    units: dict[str, bytes]
    rows: np.ndarray

    @property
    def k_next(self) -> int:
        return int(self.master["k_next"])

    def unit_file(self, run_dir: Path, name: str) -> Path:
        """Where the state of unit ``name`` was read from."""
        return Path(run_dir) / CHECKPOINT_DIR / f"{name}.fmustate"


class Checkpointer:
    """Writes ``out_dir/checkpoint`` at every completed orbit of a plan (not at the last step)."""

    def __init__(self, out_dir: Path, plan: RunPlan):
        self.out_dir = Path(out_dir)
        self.every_steps = plan.orbit_steps
        self.total_steps = plan.steps
        self.name = plan.name
        self.fingerprint = plan.fingerprint()

    def due(self, k_next: int) -> bool:
        return k_next % self.every_steps == 0 and k_next < self.total_steps

    def write(self, *, k_next: int, unit_states: Mapping[str, bytes], master: Mapping[str, Any]) -> None:
        """Replace ``out_dir/checkpoint`` atomically (written beside it, then renamed)."""
        state = MASTER_STATE.dump({"version": CHECKPOINT_VERSION, "scenario": self.name, "fingerprint": self.fingerprint,
                                   "k_next": k_next, **master}, "master")
        tmp = self.out_dir / f".{CHECKPOINT_DIR}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for name, data in unit_states.items():
            (tmp / f"{name}.fmustate").write_bytes(data)
        (tmp / MASTER_FILE).write_text(json.dumps(state), encoding="utf-8")
        final = self.out_dir / CHECKPOINT_DIR
        old = self.out_dir / f".{CHECKPOINT_DIR}.old"
        shutil.rmtree(old, ignore_errors=True)
        if final.exists():
            os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)


def _master_state(where: Path) -> dict[str, Any]:
    """``master.json`` read and checked: every field by :data:`MASTER_STATE`, the version first."""
    try:
        state = json.loads((where / MASTER_FILE).read_bytes())
    except OSError as exc:
        raise CheckpointError(f"{where}: no usable checkpoint ({type(exc).__name__}: {exc})") from None
    except ValueError as exc:  # not UTF-8, not JSON
        raise CheckpointError(f"{where}: {MASTER_FILE} is not a checkpoint's JSON ({type(exc).__name__}: {exc})") from None
    version = state.get("version") if isinstance(state, dict) else None
    if version != CHECKPOINT_VERSION:
        raise CheckpointError(f"{where}: checkpoint version {version!r}, this master writes {CHECKPOINT_VERSION}")
    try:
        MASTER_STATE.check(state, "master")
    except StateRefused as exc:
        raise CheckpointError(f"{where}: {MASTER_FILE} refused: {exc}") from None
    return state


def read_checkpoint(run_dir: Path, plan: RunPlan) -> Checkpoint:
    """The checkpoint of ``run_dir``, checked to belong to ``plan`` (the units' states are checked
    by the units themselves, when the run restores them)."""
    where = Path(run_dir) / CHECKPOINT_DIR
    master = _master_state(where)
    if master["fingerprint"] != plan.fingerprint():
        raise CheckpointError(f"{where}: written by another scenario or other parameters ({master['scenario']!r}); resume needs the same one")
    if master["k_next"] > plan.steps or master["k_next"] < 0:
        raise CheckpointError(f"{where}: checkpoint at t = {master['k_next'] * STEP_S:.0f} s is outside the scenario")
    try:
        states = {name: (where / f"{name}.fmustate").read_bytes() for name in UNIT_ORDER}
        series = read_time_series(Path(run_dir) / SERIES_DIR)
    except (OSError, SeriesError) as exc:
        raise CheckpointError(f"{where}: no usable checkpoint ({type(exc).__name__}: {exc})") from None
    if list(series) != master["columns"]:
        raise CheckpointError(f"{where}: the time series' columns are not those of the checkpoint")
    if series["time"].size < master["k_next"]:
        raise CheckpointError(f"{where}: the time series holds {series['time'].size} rows, the checkpoint is at row {master['k_next']}")
    rows = np.column_stack([series[n][:master["k_next"]] for n in series])
    return Checkpoint(master, states, rows)


__all__ = ["CHECKPOINT_DIR", "CHECKPOINT_VERSION", "Checkpoint", "CheckpointError", "Checkpointer", "MASTER_FILE", "MASTER_STATE",
           "read_checkpoint"]
