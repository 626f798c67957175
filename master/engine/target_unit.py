"""The taff unit on a target computer (``taff run --target HOST:PORT``), with :class:`FmuUnit`'s interface.

The co-simulation drives it exactly as it drives ``fmus/taff.fmu``: start values in
initialization mode, ports set and got by name, one ``do_step`` per 10 s cycle, the FMU state for
checkpoints.  Underneath, each ``do_step`` is one STEP request of the link (:mod:`taff_target`)
carrying every input, and its reply carries every output and the flight software's CPU time for
the call; values set and got between steps stay here.  The variables are those of the project's
``fmus/taff.fmu`` (its modelDescription is this unit's), which must match the link's layout.

A lost link (the target killed, unreachable, silent past the timeout) is a :class:`UnitError`
naming the target's address, the call, the step and the time; the run keeps its record and
``--resume`` continues it on a target that is back.
"""

from __future__ import annotations

import time
from collections import deque
from operator import itemgetter
from pathlib import Path
from typing import Any, Iterable, Mapping

from fmpy import read_model_description

from master.engine.fmi import STATUS_NAMES, UnitError, port_type
from taff_target.client import DEFAULT_TIMEOUT_S, LinkLost, TargetClient, TargetRefused
from taff_target.layout import INPUTS, OUTPUTS, PARAMETERS, BLOCKS
from taff_target.server import parse_address

_WIRE_TYPE = {"Real": float, "Integer": int, "Boolean": int}
"""What a value is on the master's side of a port (fmpy's ctypes arrays give an fmi2Boolean as an int)."""


class TargetPort:
    """A fixed group of variables, got and set by name (:class:`master.engine.fmi.Port`'s role)."""

    def __init__(self, names: tuple[str, ...], kind: str):
        self.names, self.kind, self.n = names, kind, len(names)
        self.gather = itemgetter(*names) if len(names) > 1 else (lambda values, _n=names[0]: (values[_n],))
        self.sent = None


class TargetUnit:
    """One instance of the taff unit on the target at ``address``, driven by name."""

    def __init__(self, name: str, address: str, *, model_description: Path, token_file: Path | None = None,
                 timeout_s: float = DEFAULT_TIMEOUT_S, event_category: str | None = None):
        self.name = name
        self.event_category = event_category
        self.events: list[str] = []
        """The lines the target logged under ``event_category`` (the flight software's events), until the master takes them."""
        host, port = parse_address(address)
        self.address = f"tcp://{host}:{port}"
        self.path = Path(model_description)
        self.md = read_model_description(str(self.path))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self._check_layout()
        self.token_file, self.timeout_s = token_file, timeout_s
        self.values: dict[str, Any] = {v.name: _WIRE_TYPE[v.type](v.default) for b in BLOCKS for v in b.variables}
        self.messages: deque[str] = deque(maxlen=8)
        self.time_s = self.start_s = 0.0
        self.step_s = 10.0
        self.client: TargetClient | None = None
        self.fsw_cpu_ns = 0
        """The flight software's CPU time of the last step, as the target measured it (ns)."""
        self.round_trip_ns = 0
        """The last step's round trip on the link, request sent to reply read (ns)."""
        self._inputs = itemgetter(*INPUTS.names)
        self._params = itemgetter(*PARAMETERS.names)
        self._initialized = False

    def _check_layout(self) -> None:
        """The FMU description this unit stands for must hold the link's variables, typed alike."""
        wrong = [v.name for b in BLOCKS for v in b.variables
                 if v.name not in self.variables or self.variables[v.name].type != v.type or self.variables[v.name].causality != v.causality]
        if wrong:
            raise UnitError(self.name, "link layout", 0.0, f"{self.path} does not match the link's interface", wrong[:5])

    # -- errors -------------------------------------------------------------------------------------
    def _lost(self, call: str, exc: Exception) -> UnitError:
        step = round((self.time_s - self.start_s) / self.step_s)
        text = str(exc)
        if isinstance(exc, LinkLost) and not text.startswith("target "):
            text = f"target {self.address}: {text}"
        what = "refused" if isinstance(exc, TargetRefused) else "link lost"
        return UnitError(self.name, call, self.time_s, f"{what} at step {step}", messages=[text, *self._events()])

    def _events(self) -> list[str]:
        """The unit's messages, with what the target logged since (its events apart, in :attr:`events`)."""
        if self.client is None:
            return []
        for status, category, text in self.client.events:
            if self.event_category is not None and category == self.event_category:
                self.events.append(text)
            else:
                self.messages.append(f"[{STATUS_NAMES[status] if status < 6 else status}] {text}")
        self.client.events.clear()
        return list(self.messages)

    def _check(self, call: str, status: int, variables: Iterable[str] = ()) -> None:
        if status > 1:
            raise UnitError(self.name, call, self.time_s, STATUS_NAMES[status] if status < 6 else str(status), variables, self._events())

    # -- lifecycle ------------------------------------------------------------------------------------
    def instantiate(self, *, start_time_s: float, stop_time_s: float) -> None:
        self.start_s = self.time_s = start_time_s
        self._stop_s = stop_time_s
        try:
            self.client = TargetClient(self.address, token_file=self.token_file, timeout_s=self.timeout_s)
            self._check("fmi2Instantiate", self.client.instantiate(self.name))
        except (LinkLost, TargetRefused) as exc:
            raise self._lost("fmi2Instantiate", exc) from None

    def set_parameters(self, values: Mapping[str, Any]) -> None:
        for name, value in values.items():
            var = self.variables.get(name)
            if var is None or name not in self.values:
                raise UnitError(self.name, "set parameter", self.time_s, "unknown variable", [name])
            self.values[name] = _WIRE_TYPE[var.type](value)

    def exit_initialization(self) -> None:
        try:
            status, outputs = self.client.initialize(self.start_s, self._stop_s, self._params(self.values), self._inputs(self.values))
        except (LinkLost, TargetRefused) as exc:
            raise self._lost("fmi2ExitInitializationMode", exc) from None
        self._check("fmi2ExitInitializationMode", status)
        self.values.update(zip(OUTPUTS.names, outputs))
        self._initialized = True

    def port(self, names: Iterable[str]) -> TargetPort:
        names = tuple(names)
        linked = {n: self.variables[n] for n in names if n in self.values}
        return TargetPort(names, port_type(self.name, linked, names, self.time_s))

    def get(self, port: TargetPort) -> list:
        return list(port.gather(self.values))

    def set(self, port: TargetPort, values) -> None:
        self.values.update(zip(port.names, values))

    set_changed = set

    def do_step(self, t_s: float, h_s: float) -> None:
        self.time_s, self.step_s = t_s, h_s
        c0 = time.perf_counter_ns()
        try:
            status, self.fsw_cpu_ns, outputs = self.client.step(t_s, h_s, self._inputs(self.values))
        except (LinkLost, TargetRefused) as exc:
            raise self._lost("fmi2DoStep", exc) from None
        self.round_trip_ns = time.perf_counter_ns() - c0
        self._check("fmi2DoStep", status)
        self.values.update(zip(OUTPUTS.names, outputs))
        self.time_s = t_s + h_s
        if self.client.events:
            self._events()

    def get_state_bytes(self) -> bytes:
        try:
            status, data = self.client.get_state()
        except (LinkLost, TargetRefused) as exc:
            raise self._lost("fmi2GetFMUstate", exc) from None
        self._check("fmi2GetFMUstate", status)
        return data

    def set_state_bytes(self, data: bytes) -> None:
        try:
            status, params, inputs, outputs = self.client.set_state(data)
        except (LinkLost, TargetRefused) as exc:
            raise self._lost("fmi2SetFMUstate", exc) from None
        self._check("fmi2SetFMUstate", status)
        for block, values in zip(BLOCKS, (params, inputs, outputs)):
            self.values.update(zip(block.names, values))

    def close(self) -> None:
        """Terminate and free the instance on the target, whatever state it is in (a lost link: nothing to do)."""
        client, self.client = self.client, None
        if client is None:
            return
        try:
            if self._initialized:
                self._initialized = False
                client.terminate()
        except (LinkLost, TargetRefused):
            pass
        client.free()


__all__ = ["TargetPort", "TargetUnit"]
