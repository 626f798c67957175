"""CCSDS Space Packets (CCSDS 133.0-B-2) over a stream socket: the link's framing.

Each message of :mod:`taff_target.layout` travels as the packet data field of one Space Packet
(6-byte primary header: version 0, packet type TC from the client and TM from the target, no
secondary header, the stream's APID, sequence flags and a 14-bit sequence count per APID, the
data length minus one), or, when longer than 65536 bytes (an FMU state may be), as a group of
segmented packets (first, continuation..., last) whose data fields concatenate to it.  The
header's words come from the ``spacepackets`` package: each APID's packet identification word is
``PacketId(...).raw()`` and each sequence control word ``PacketSeqCtrl(...).raw()``, made once per
APID and flag; a received header whose identification word is not one this end expects is parsed
by ``SpacePacketHeader.unpack`` to say what is wrong with it.

A packet that breaks the framing (another version or packet type, a secondary header, an unknown
APID, a sequence count out of order, a segment out of place, a message above
:data:`~taff_target.layout.MAX_MESSAGE`) raises :class:`PacketRefused`; a peer that closes or
goes silent past the socket's timeout raises :class:`LinkLost`.
"""

from __future__ import annotations

import socket
import struct

from spacepackets.ccsds.spacepacket import PacketId, PacketSeqCtrl, PacketType, SequenceFlags, SpacePacketHeader

from taff_target.layout import MAX_MESSAGE, MAX_PACKET_DATA

HEADER_BYTES = 6
_WORDS = struct.Struct(">HHH")
_COUNT_MASK = 0x3FFF


class LinkLost(ConnectionError):
    """The peer closed the connection, reset it, or did not answer within the timeout."""


class PacketRefused(ValueError):
    """A packet or message that does not follow the link's framing (the reason in the message)."""


def _read_exact(reader, n: int) -> bytes:
    try:
        data = reader.read(n)
    except socket.timeout:
        raise LinkLost("no answer within the timeout") from None
    except OSError as exc:
        raise LinkLost(f"connection lost: {exc.strerror or exc}") from None
    if len(data) < n:
        raise LinkLost("connection closed by the peer" if not data else f"connection closed mid-packet ({len(data)} of {n} bytes)")
    return data


class PacketLink:
    """One end of the link on a connected stream socket.

    ``sends``: the packet type this end sends (TC for the client, TM for the target); it expects
    the other.  ``apids_in``: the APIDs it accepts.  ``max_message``: the longest message it
    accepts (bytes).
    """

    def __init__(self, sock: socket.socket, *, sends: PacketType, apids_in: tuple[int, ...], max_message: int = MAX_MESSAGE):
        self.sock = sock
        self.sends = sends
        self.expects = PacketType.TM if sends == PacketType.TC else PacketType.TC
        self.apids_in = apids_in
        self.max_message = max_message
        self._reader = sock.makefile("rb", buffering=65536)
        self._count_out: dict[int, int] = {}
        self._count_in: dict[int, int] = {}
        self._id_out: dict[int, int] = {}
        """Packet identification word of each APID this end sends (spacepackets' PacketId)."""
        self._id_in = {PacketId(self.expects, False, apid).raw(): apid for apid in apids_in}
        """The identification words this end accepts, to their APID."""
        self._flags_word = {f: PacketSeqCtrl(f, 0).raw() for f in SequenceFlags}
        """The sequence control word of each flag with count 0 (the count is OR-ed in)."""
        self._flags_of = {w >> 14: f for f, w in self._flags_word.items()}

    # -- sending ----------------------------------------------------------------------------------
    def _header(self, apid: int, flags: SequenceFlags, length: int) -> bytes:
        count = self._count_out.get(apid, 0)
        self._count_out[apid] = (count + 1) & _COUNT_MASK
        word = self._id_out.get(apid)
        if word is None:
            word = self._id_out[apid] = PacketId(self.sends, False, apid).raw()
        return _WORDS.pack(word, self._flags_word[flags] | count, length - 1)

    def packets(self, apid: int, message: bytes) -> bytes:
        """The packet(s) of ``message`` on ``apid``, as bytes ready to send."""
        if not message:
            raise ValueError("a packet data field holds at least one byte")
        if len(message) <= MAX_PACKET_DATA:
            return self._header(apid, SequenceFlags.UNSEGMENTED, len(message)) + message
        chunks = [message[i:i + MAX_PACKET_DATA] for i in range(0, len(message), MAX_PACKET_DATA)]
        flags = [SequenceFlags.FIRST_SEGMENT, *([SequenceFlags.CONTINUATION_SEGMENT] * (len(chunks) - 2)), SequenceFlags.LAST_SEGMENT]
        return b"".join(self._header(apid, f, len(c)) + c for f, c in zip(flags, chunks))

    def send(self, apid: int, message: bytes) -> None:
        """Send ``message`` on ``apid`` (segmented when longer than one packet)."""
        self.send_raw(self.packets(apid, message))

    def send_raw(self, data: bytes) -> None:
        try:
            self.sock.sendall(data)
        except socket.timeout:
            raise LinkLost("could not send within the timeout") from None
        except OSError as exc:
            raise LinkLost(f"connection lost: {exc.strerror or exc}") from None

    # -- receiving --------------------------------------------------------------------------------
    def _packet(self) -> tuple[int, SequenceFlags, bytes]:
        raw = _read_exact(self._reader, HEADER_BYTES)
        ident, control, length = _WORDS.unpack(raw)
        apid = self._id_in.get(ident)
        if apid is None:
            raise PacketRefused(self._why_not(raw))
        expected = self._count_in.get(apid, 0)
        if control & _COUNT_MASK != expected:
            raise PacketRefused(f"sequence count {control & _COUNT_MASK} on APID 0x{apid:03X}, expected {expected}")
        self._count_in[apid] = (expected + 1) & _COUNT_MASK
        return apid, self._flags_of[control >> 14], _read_exact(self._reader, length + 1)

    def _why_not(self, raw: bytes) -> str:
        """Why a header whose identification word this end does not accept is refused (spacepackets' reading of it)."""
        try:
            header = SpacePacketHeader.unpack(raw)
        except Exception as exc:  # noqa: BLE001 - spacepackets raises ValueError and others
            return f"unreadable primary header {raw.hex()}: {exc}"
        if header.ccsds_version != 0:
            return f"packet version {header.ccsds_version}, expected 0"
        if header.packet_type != self.expects:
            return f"packet type {header.packet_type.name}, expected {self.expects.name}"
        if header.sec_header_flag:
            return "secondary header flag set: this link's packets have none"
        return f"APID 0x{header.apid:03X} is not one this end receives ({', '.join(f'0x{a:03X}' for a in self.apids_in)})"

    def receive(self) -> tuple[int, bytes]:
        """The next message: (APID, its bytes), segments joined."""
        apid, flags, data = self._packet()
        if flags == SequenceFlags.UNSEGMENTED:
            return apid, data
        if flags != SequenceFlags.FIRST_SEGMENT:
            raise PacketRefused(f"a {flags.name} packet without a first segment")
        parts, size = [data], len(data)
        while flags != SequenceFlags.LAST_SEGMENT:
            more_apid, flags, data = self._packet()
            if more_apid != apid or flags in (SequenceFlags.UNSEGMENTED, SequenceFlags.FIRST_SEGMENT):
                raise PacketRefused(f"segment group on APID 0x{apid:03X} interrupted by a {flags.name} packet on 0x{more_apid:03X}")
            size += len(data)
            if size > self.max_message:
                raise PacketRefused(f"message above {self.max_message} bytes (oversized)")
            parts.append(data)
        return apid, b"".join(parts)

    def close(self) -> None:
        try:
            self._reader.close()
        finally:
            self.sock.close()


__all__ = ["HEADER_BYTES", "LinkLost", "PacketLink", "PacketRefused", "PacketType"]
