"""The link's payloads, generated from the TAFF unit's interface declaration: the one place they are defined.

Every message of the link (:mod:`taff_target.packets` frames them as CCSDS Space Packets) is a
service code (one byte) and a body.  The bodies that carry FMU values are *blocks*: every variable
of one causality of :data:`taff_fmu.interface.INTERFACE`, in the FMU's value-reference order, each
as its FMI type travels (Real: IEEE 754 binary64, Integer: int32, Boolean: one byte 0/1), all
big-endian (network order, as CCSDS packets are).  Three blocks:

- ``PARAMETERS``: the unit's parameters (set once, at initialisation);
- ``INPUTS``: navigation solutions, ISL flags, telecommands, announced ground maneuvers (every step);
- ``OUTPUTS``: estimate, state machines, commands, telemetry, flags (every reply).

The same description renders the packet table of docs/interfaces.md (:func:`packet_table`) and
the C header of the standalone FMU's shim (:func:`c_header`), so the three cannot disagree; the
interface's digest (:data:`INTERFACE_DIGEST`) is checked when a client connects.

Standard library only (the target is frozen with it).
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import dataclass
from functools import cached_property

from fmu_support.interface import BOOLEAN, INPUT, INTEGER, OUTPUT, PARAMETER, REAL, Var
from taff_fmu.interface import INTERFACE

PROTOCOL_VERSION = 1
"""Version of the message set below; part of the digest."""

APID_IN = 0x100
"""Inputs and telecommands in: every request of the client (packet type TC)."""
APID_OUT = 0x101
"""Outputs and telemetry out: every reply of the target (packet type TM)."""
APID_EVENTS = 0x102
"""Events out: what the flight software logged while serving a request (packet type TM), sent before its reply."""
APID_NAMES = {APID_IN: "inputs and telecommands in", APID_OUT: "outputs and telemetry out", APID_EVENTS: "events out"}

_CODE = {REAL: "d", INTEGER: "i", BOOLEAN: "B"}
"""struct codes of the FMI types on the wire (big-endian: the ``>`` of :attr:`Block.format`)."""
_WIRE = {REAL: "binary64", INTEGER: "int32", BOOLEAN: "uint8 (0/1)"}
_SIZE = {REAL: 8, INTEGER: 4, BOOLEAN: 1}


@dataclass(frozen=True)
class Block:
    """The variables of one causality, in value-reference order, as they travel."""

    name: str
    variables: tuple[Var, ...]
    value_references: tuple[int, ...]

    @cached_property
    def format(self) -> str:
        """The block's ``struct`` format (big-endian, no padding)."""
        return ">" + "".join(_CODE[v.type] for v in self.variables)

    @cached_property
    def size(self) -> int:
        """Bytes of the block."""
        return struct.calcsize(self.format)

    @cached_property
    def names(self) -> tuple[str, ...]:
        return tuple(v.name for v in self.variables)


def _block(name: str, causality: str) -> Block:
    pairs = [(vr, v) for vr, v in enumerate(INTERFACE) if v.causality == causality]
    return Block(name, tuple(v for _, v in pairs), tuple(vr for vr, _ in pairs))


PARAMETERS = _block("PARAMETERS", PARAMETER)
INPUTS = _block("INPUTS", INPUT)
OUTPUTS = _block("OUTPUTS", OUTPUT)
BLOCKS = (PARAMETERS, INPUTS, OUTPUTS)


@dataclass(frozen=True)
class Message:
    """One message of the link: its service code, direction, APID and body (text for the table)."""

    code: int
    name: str
    apid: int
    body: str
    meaning: str


# -- the message set (service codes: requests 0x01.., their replies code | 0x80) ----------------
HELLO, INSTANTIATE, INITIALIZE, STEP, RESET, TERMINATE, GET_STATE, SET_STATE, FREE = range(1, 10)
REPLY = 0x80
"""A reply's code is its request's code | REPLY."""
GREETING = 0x80
"""The target's first message on a connection (APID_OUT)."""
EVENT = 0x90
"""An event packet (APID_EVENTS)."""
REFUSED = 0xFF
"""The target's answer to a packet it refuses (malformed, truncated, oversized, unknown, out of order)."""

STATUS = ("OK", "Warning", "Discard", "Error", "Fatal")
"""FMI 2.0 status codes, as a reply's status byte carries them."""

TEXT = "u16 n, n bytes UTF-8"
MESSAGES = (
    Message(GREETING, "GREETING", APID_OUT, f"u16 protocol version, 32 B interface digest, 16 B nonce, u8 token required, {TEXT} target build",
            "first message of the target on every connection"),
    Message(HELLO, "HELLO", APID_IN, f"u16 protocol version, 32 B interface digest, 32 B HMAC-SHA256(token, nonce) or zeros, {TEXT} client build",
            "the client's answer to the greeting"),
    Message(HELLO | REPLY, "HELLO reply", APID_OUT, f"u8 status, {TEXT} reason (empty when accepted)", "accepted (OK) or refused (Error, then the target closes)"),
    Message(INSTANTIATE, "INSTANTIATE", APID_IN, f"{TEXT} instance name, u8 logging on", "fmi2Instantiate"),
    Message(INSTANTIATE | REPLY, "INSTANTIATE reply", APID_OUT, "u8 status", ""),
    Message(INITIALIZE, "INITIALIZE", APID_IN, "f64 start time, u8 stop time defined, f64 stop time, PARAMETERS, INPUTS",
            "fmi2SetupExperiment, fmi2EnterInitializationMode, the values set, fmi2ExitInitializationMode"),
    Message(INITIALIZE | REPLY, "INITIALIZE reply", APID_OUT, "u8 status, OUTPUTS", "the outputs at the start time"),
    Message(STEP, "STEP", APID_IN, "f64 current time, f64 step size, INPUTS", "fmi2DoStep with the inputs of the step"),
    Message(STEP | REPLY, "STEP reply", APID_OUT, "u8 status, u64 flight software CPU time (ns), OUTPUTS",
            "the outputs at current time + step size; the CPU time the target's thread spent in the step"),
    Message(RESET, "RESET", APID_IN, "(empty)", "fmi2Reset"),
    Message(RESET | REPLY, "RESET reply", APID_OUT, "u8 status", ""),
    Message(TERMINATE, "TERMINATE", APID_IN, "(empty)", "fmi2Terminate"),
    Message(TERMINATE | REPLY, "TERMINATE reply", APID_OUT, "u8 status", ""),
    Message(GET_STATE, "GET_STATE", APID_IN, "(empty)", "fmi2GetFMUstate (and serialize)"),
    Message(GET_STATE | REPLY, "GET_STATE reply", APID_OUT, "u8 status, u32 n, n bytes FMU state", "the unit's whole state, data-only format"),
    Message(SET_STATE, "SET_STATE", APID_IN, "u32 n, n bytes FMU state", "fmi2SetFMUstate (of a deserialized state)"),
    Message(SET_STATE | REPLY, "SET_STATE reply", APID_OUT, "u8 status, PARAMETERS, INPUTS, OUTPUTS", "every value after the state was applied"),
    Message(FREE, "FREE", APID_IN, "(empty)", "fmi2FreeInstance: the target closes the connection (a target the FMU started exits)"),
    Message(EVENT, "EVENT", APID_EVENTS, f"u8 status, {TEXT} category, {TEXT} message", "a message the flight software logged (FMI logger)"),
    Message(REFUSED, "REFUSED", APID_OUT, f"{TEXT} reason", "a packet the target refused; it stays up"),
)
"""Every message of the link."""

MAX_PACKET_DATA = 65536
"""Largest packet data field of a CCSDS Space Packet (its length field is 16 bits, minus one)."""
MAX_MESSAGE = 4 * 1024 * 1024
"""Largest message either side accepts (an FMU state travels segmented); a longer one is refused as oversized."""


_REQUEST_SIZES = {INITIALIZE: 1 + 17 + PARAMETERS.size + INPUTS.size, STEP: 1 + 16 + INPUTS.size,
                  RESET: 1, TERMINATE: 1, GET_STATE: 1, FREE: 1}


def request_size(code: int) -> int | None:
    """The exact length of a fixed-size request (code byte included), None for a variable one."""
    return _REQUEST_SIZES.get(code)


def _digest_text() -> str:
    lines = [f"taff-link {PROTOCOL_VERSION}", f"apids {APID_IN} {APID_OUT} {APID_EVENTS}"]
    lines += [f"{vr} {v.name} {v.type} {v.causality}" for vr, v in enumerate(INTERFACE)]
    return "\n".join(lines) + "\n"


INTERFACE_DIGEST = hashlib.sha256(_digest_text().encode()).digest()
"""SHA-256 of the protocol version, the APIDs and every variable (value reference, name, type,
causality): a client and a target whose digests differ are from different builds and are refused."""


def build_name() -> str:
    """This build, as the greeting and the hello name it: package, version, short digest."""
    try:
        from importlib.metadata import version

        v = version("taff-cosim")
    except Exception:  # noqa: BLE001 - a frozen target has no distribution metadata
        v = "frozen"
    return f"taff-cosim {v}, interface {INTERFACE_DIGEST.hex()[:12]}"


# -- rendered for people and for C --------------------------------------------------------------
def packet_table() -> str:
    """docs/interfaces.md's packet table (Markdown): the APIDs, the messages, the blocks."""
    rows = ["| APID | stream |", "|---|---|"]
    rows += [f"| `0x{apid:03X}` | {name} |" for apid, name in APID_NAMES.items()]
    rows += ["", "| code | message | APID | body (big-endian) | meaning |", "|---|---|---|---|---|"]
    rows += [f"| `0x{m.code:02X}` | {m.name} | `0x{m.apid:03X}` | {m.body} | {m.meaning} |" for m in MESSAGES]
    rows += ["", "| block | bytes | variables, in order (FMI type on the wire) |", "|---|---|---|"]
    for b in BLOCKS:
        listed = ", ".join(f"`{v.name}` ({_WIRE[v.type]})" for v in b.variables)
        rows.append(f"| {b.name} | {b.size} | {listed} |")
    rows += ["", f"Interface digest (SHA-256): `{INTERFACE_DIGEST.hex()}`."]
    return "\n".join(rows) + "\n"


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def c_header() -> str:
    """The standalone FMU shim's ``taff_link_layout.h``: every variable, the blocks, codes and APIDs."""
    kinds = {REAL: "TL_REAL", INTEGER: "TL_INTEGER", BOOLEAN: "TL_BOOLEAN"}
    causal = {PARAMETER: "TL_PARAMETER", INPUT: "TL_INPUT", OUTPUT: "TL_OUTPUT"}
    out = ["/* Generated by taff_target.layout.c_header() from taff_fmu/interface.py: do not edit. */",
           "#ifndef TAFF_LINK_LAYOUT_H", "#define TAFF_LINK_LAYOUT_H", "",
           f"#define TL_PROTOCOL_VERSION {PROTOCOL_VERSION}",
           f"#define TL_APID_IN 0x{APID_IN:03X}", f"#define TL_APID_OUT 0x{APID_OUT:03X}", f"#define TL_APID_EVENTS 0x{APID_EVENTS:03X}",
           f"#define TL_MAX_PACKET_DATA {MAX_PACKET_DATA}", f"#define TL_MAX_MESSAGE {MAX_MESSAGE}",
           *(f"#define TL_{n} 0x{c:02X}" for n, c in (("HELLO", HELLO), ("INSTANTIATE", INSTANTIATE), ("INITIALIZE", INITIALIZE),
                                                     ("STEP", STEP), ("RESET", RESET), ("TERMINATE", TERMINATE), ("GET_STATE", GET_STATE),
                                                     ("SET_STATE", SET_STATE), ("FREE", FREE), ("REPLY", REPLY), ("GREETING", GREETING),
                                                     ("EVENT", EVENT), ("REFUSED", REFUSED))),
           f"#define TL_N_VARIABLES {len(INTERFACE)}",
           *(f"#define TL_{b.name}_COUNT {len(b.variables)}\n#define TL_{b.name}_BYTES {b.size}" for b in BLOCKS),
           "", "enum tl_type { TL_REAL, TL_INTEGER, TL_BOOLEAN };", "enum tl_causality { TL_PARAMETER, TL_INPUT, TL_OUTPUT };",
           "struct tl_variable { const char *name; enum tl_type type; enum tl_causality causality; double start; };", "",
           "static const unsigned char TL_INTERFACE_DIGEST[32] = {" + ", ".join(f"0x{b:02x}" for b in INTERFACE_DIGEST) + "};",
           "", "/* indexed by value reference */", "static const struct tl_variable TL_VARIABLES[TL_N_VARIABLES] = {"]
    for v in INTERFACE:
        start = float(v.default)
        text = "NAN" if start != start else repr(start) if start not in (float("inf"), float("-inf")) else ("INFINITY" if start > 0 else "-INFINITY")
        out.append(f"    {{{_c_string(v.name)}, {kinds[v.type]}, {causal[v.causality]}, {text}}},")
    out.append("};")
    for b in BLOCKS:
        out.append(f"static const unsigned TL_{b.name}_VRS[TL_{b.name}_COUNT] = {{{', '.join(map(str, b.value_references))}}};")
    out += ["", "#endif", ""]
    return "\n".join(out)


__all__ = ["APID_EVENTS", "APID_IN", "APID_OUT", "BLOCKS", "Block", "INPUTS", "INTERFACE_DIGEST", "MAX_MESSAGE", "MAX_PACKET_DATA",
           "MESSAGES", "OUTPUTS", "PARAMETERS", "PROTOCOL_VERSION", "STATUS", "build_name", "c_header", "packet_table", "request_size"]
