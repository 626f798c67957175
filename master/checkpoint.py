"""Checkpoints of a run: written at the end of every completed orbit, resumed bit for bit.

``<run>/checkpoint/`` holds the serialized FMU state of each unit (fmi2GetFMUstate +
fmi2SerializeFMUstate; each slave saves its whole internal state), ``master.pkl`` (the step
counter, the units' last outputs, the truth-side state, the wire-fault hooks, the run plan's
fingerprint) and the length of the time series then.  A resumed run restores them and
continues; the time series comes out byte for byte the same as an uninterrupted run's.
"""

from __future__ import annotations

import os
import pickle
import shutil
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from master.connections import UNIT_ORDER
from master.plan import RunPlan
from master.schema import STEP_S

CHECKPOINT_DIR = "checkpoint"
CHECKPOINT_VERSION = 3
"""3 since the orbit unit integrates its states inside a burn (a version-2 checkpoint taken inside a
burn would replay its old look-ahead there and interpolate: read_checkpoint refuses it)."""


class CheckpointError(ValueError):
    """A checkpoint cannot be resumed (missing, another scenario, another version)."""


@dataclass(frozen=True)
class Checkpoint:
    """What a checkpoint holds: the master's state, each unit's serialized FMU state, and the
    time-series bytes up to it."""

    master: dict[str, Any]
    units: dict[str, bytes]
    csv: bytes

    @property
    def k_next(self) -> int:
        return int(self.master["k_next"])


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

    def write(self, *, k_next: int, unit_states: Mapping[str, bytes], master: Mapping[str, Any], csv_bytes: int) -> None:
        """Replace ``out_dir/checkpoint`` atomically (written beside it, then renamed)."""
        state = {"version": CHECKPOINT_VERSION, "scenario": self.name, "fingerprint": self.fingerprint,
                 "k_next": k_next, "csv_bytes": csv_bytes, **master}
        tmp = self.out_dir / f".{CHECKPOINT_DIR}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        for name, data in unit_states.items():
            (tmp / f"{name}.fmustate").write_bytes(data)
        (tmp / "master.pkl").write_bytes(pickle.dumps(state))
        final = self.out_dir / CHECKPOINT_DIR
        old = self.out_dir / f".{CHECKPOINT_DIR}.old"
        shutil.rmtree(old, ignore_errors=True)
        if final.exists():
            os.replace(final, old)
        os.replace(tmp, final)
        shutil.rmtree(old, ignore_errors=True)


def read_checkpoint(run_dir: Path, plan: RunPlan) -> Checkpoint:
    """The checkpoint of ``run_dir``, checked to belong to ``plan``."""
    where = Path(run_dir) / CHECKPOINT_DIR
    try:
        master = pickle.loads((where / "master.pkl").read_bytes())
        states = {name: (where / f"{name}.fmustate").read_bytes() for name in UNIT_ORDER}
        with open(Path(run_dir) / "timeseries.csv", "rb") as fh:
            csv = fh.read(master["csv_bytes"])
    except (OSError, pickle.UnpicklingError, KeyError, EOFError, AttributeError) as exc:
        raise CheckpointError(f"{where}: no usable checkpoint ({type(exc).__name__}: {exc})") from None
    if master.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"{where}: checkpoint version {master.get('version')!r}, this master writes {CHECKPOINT_VERSION}")
    if master["fingerprint"] != plan.fingerprint():
        raise CheckpointError(f"{where}: written by another scenario or other parameters ({master['scenario']!r}); resume needs the same one")
    if len(csv) != master["csv_bytes"]:
        raise CheckpointError(f"{where}: timeseries.csv is shorter than at the checkpoint")
    if master["k_next"] > plan.steps:
        raise CheckpointError(f"{where}: checkpoint at t = {master['k_next'] * STEP_S:.0f} s is beyond the scenario's end")
    return Checkpoint(master, states, csv)


__all__ = ["CHECKPOINT_DIR", "CHECKPOINT_VERSION", "Checkpoint", "CheckpointError", "Checkpointer", "read_checkpoint"]
