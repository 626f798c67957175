"""The target computer of the paper's testbed (Fig. 6): the TAFF unit as a process of its own.

``taff target --listen HOST:PORT`` (or ``python -m taff_target``) serves one client at a time.
A connection opens with the target's GREETING (protocol version, interface digest, a nonce); the
client's HELLO must carry the same digest and, when the target has a token, HMAC-SHA256(token,
nonce).  Then each request gets one reply: INSTANTIATE, INITIALIZE (parameters and start inputs),
a STEP per 10 s cycle (the inputs in; outputs, telemetry, flags and the flight software's CPU
time out), RESET, TERMINATE, GET_STATE / SET_STATE, FREE.  What the unit logs while serving a
request goes out first, as EVENT packets.

The unit is the same slave class as ``fmus/taff.fmu``'s (:class:`taff_fmu.taff_slave.Taff`),
driven through the same entry points pythonfmu's C layer calls, so the outputs, the FMU state
and the log are those of the in-process unit, bit for bit on the same numpy build.

Bad input never stops the target: a packet that breaks the framing closes that connection, a
message that cannot be read is answered REFUSED; both are logged, and the target serves the next
client.  It binds 127.0.0.1 unless told otherwise; another address needs ``--allow-remote`` and a
``--token-file``.  Started by the standalone FMU (``--fd N``: one connection handed over), it
serves that one client and exits when it leaves, or when its parent process dies.
"""

from __future__ import annotations

import argparse
import hmac
import hashlib
import ipaddress
import logging
import os
import secrets
import select
import socket
import sys
import threading
import time
from operator import itemgetter
from pathlib import Path

from taff_target import messages as msg
from taff_target.layout import (APID_EVENTS, APID_IN, APID_OUT, FREE, GET_STATE, GREETING, HELLO, INITIALIZE, INPUTS, INSTANTIATE,
                                INTERFACE_DIGEST, OUTPUTS, PARAMETERS, PROTOCOL_VERSION, REFUSED, REPLY, RESET, SET_STATE, STEP,
                                TERMINATE, Block, build_name, request_size)
from taff_target.packets import LinkLost, PacketLink, PacketRefused, PacketType

log = logging.getLogger("taff.target")

DEFAULT_PORT = 7300
HANDSHAKE_TIMEOUT_S = 10.0
"""A client must answer the greeting within this time."""
OK, WARNING, DISCARD, ERROR, FATAL = range(5)


def proof(token: bytes, nonce: bytes) -> bytes:
    """The client's proof that it holds the shared secret: HMAC-SHA256(token, nonce)."""
    return hmac.new(token, nonce, hashlib.sha256).digest()


def read_token(path: Path) -> bytes:
    """The shared secret of a token file (surrounding whitespace stripped); refuses an empty one."""
    token = Path(path).read_bytes().strip()
    if not token:
        raise ValueError(f"{path}: the token file is empty")
    return token


class _Typed:
    """A block's values between the wire and the slave, as pythonfmu's C layer moves them: through
    the slave's typed entry points (``set_real``/``get_real``, ...: per FMI type, its value
    references and its positions in the block).  A Boolean is set as a Python bool, as pythonfmu
    sets it; got, it travels as 0/1.

    When every variable of the block is a plain attribute of the slave, those entry points
    (:class:`fmu_support.slave.ValueTables`) come down to one ``__dict__.update`` for a set and one
    gather (Integers through ``int()``) for a get: :meth:`set` and :meth:`get` then do exactly that,
    once for the whole block instead of once per type."""

    def __init__(self, block: Block):
        self.groups = []
        for kind in ("Real", "Integer", "Boolean"):
            pos = [i for i, v in enumerate(block.variables) if v.type == kind]
            if pos:
                take = itemgetter(*pos) if len(pos) > 1 else (lambda values, _i=pos[0]: (values[_i],))
                self.groups.append((kind.lower(), [block.value_references[i] for i in pos], pos, take))
        self.names = block.names
        self.booleans = tuple(i for i, v in enumerate(block.variables) if v.type == "Boolean")
        self.integers = tuple(i for i, v in enumerate(block.variables) if v.type == "Integer")
        self.gather = itemgetter(*self.names)
        self.n = len(block.variables)

    def plain(self, slave) -> bool:
        """Whether every variable of the block is a plain attribute of ``slave`` (the direct path holds)."""
        d = slave.__dict__
        return all(n in d and "." not in n and not hasattr(type(slave), n) for n in self.names)

    def set(self, slave, values, plain: bool = False) -> None:
        """Set the block's ``values`` on ``slave`` (``plain``: by the direct path)."""
        if plain:
            values = list(values)
            for i in self.booleans:
                values[i] = bool(values[i])
            slave.__dict__.update(zip(self.names, values))
            return
        for kind, vrs, _pos, take in self.groups:
            picked = take(values)
            getattr(slave, f"set_{kind}")(vrs, list(map(bool, picked)) if kind == "boolean" else list(picked))

    def get(self, slave, plain: bool = False) -> list:
        """The block's values of ``slave`` (``plain``: by the direct path)."""
        if plain:
            out = list(self.gather(slave.__dict__))
            for i in self.integers:
                out[i] = int(out[i])
            return out
        out = [0] * self.n
        for kind, vrs, pos, _take in self.groups:
            for i, x in zip(pos, getattr(slave, f"get_{kind}")(vrs)):
                out[i] = x
        return out


_PARAMS, _INPUTS, _OUTPUTS = _Typed(PARAMETERS), _Typed(INPUTS), _Typed(OUTPUTS)


class Session:
    """One client's instance of the unit, and the requests it may send in each phase."""

    def __init__(self, link: PacketLink, *, poll_s: float = 0.0):
        self.link = link
        self.poll_s = poll_s
        """After each reply, watch the socket this long without sleeping (s; 0: block at once)."""
        self.slave = None
        self.name = "taff"
        self.initialized = False
        self.plain = False
        """Every variable a plain attribute of the slave: blocks set and got by the direct path (:class:`_Typed`)."""

    # -- the unit --------------------------------------------------------------------------------
    def _new_slave(self):
        from taff_fmu.taff_slave import Taff

        slave = Taff(instance_name=self.name)
        self.plain = all(t.plain(slave) for t in (_PARAMS, _INPUTS, _OUTPUTS))
        return slave

    def _events(self) -> None:
        """What the unit logged since the last request, as EVENT packets (before the reply)."""
        queue = self.slave.log_queue if self.slave is not None else []
        while queue:
            m = queue.pop(0)
            status = int(getattr(m.status, "value", m.status))
            self.link.send(APID_EVENTS, msg.EVENT.pack(0x90, status) + msg.text(str(m.category)) + msg.text(str(m.msg)))

    @staticmethod
    def _status(ok: bool) -> int:
        """The status pythonfmu's C layer gives a call: OK, or Discard for a step that returned False
        (what went wrong travels as an event, as pythonfmu logs it)."""
        return OK if ok else DISCARD

    # -- requests --------------------------------------------------------------------------------
    def handle(self, data: bytes) -> bytes | None:
        """The reply to one request (None: FREE, the session ends)."""
        code = data[0]
        size = request_size(code)
        if size is not None and len(data) != size:
            raise msg.MessageError(f"request 0x{code:02X} of {len(data)} bytes, its layout has {size}")
        if code not in (INSTANTIATE, FREE) and self.slave is None:
            raise msg.MessageError(f"request 0x{code:02X} before INSTANTIATE")
        handler = self._HANDLERS.get(code)
        if handler is None:
            raise msg.MessageError(f"unknown request code 0x{code:02X}")
        return handler(self, data)

    def _instantiate(self, data: bytes) -> bytes:
        r = msg.Reader(data)
        self.name = r.text() or "taff"
        r.take(msg._U8)
        r.done()
        self.slave, self.initialized = self._new_slave(), False
        return msg.status_reply(INSTANTIATE | REPLY, OK)

    def _initialize(self, data: bytes) -> bytes:
        values = msg.INIT_REQUEST.unpack(data)
        start, stop_defined, stop = values[1:4]
        params, inputs = values[4:4 + len(PARAMETERS.variables)], values[4 + len(PARAMETERS.variables):]
        s = self.slave
        s.setup_experiment(start, stop if stop_defined else None, None)
        s.enter_initialization_mode()
        _PARAMS.set(s, params, self.plain)
        _INPUTS.set(s, inputs, self.plain)
        s.exit_initialization_mode()
        self.initialized = True
        return msg.STATUS_OUTPUTS.pack(INITIALIZE | REPLY, OK, *_OUTPUTS.get(s, self.plain))

    def _step(self, data: bytes) -> bytes:
        values = msg.STEP_REQUEST.unpack(data)
        s = self.slave
        _INPUTS.set(s, values[3:], self.plain)
        c0 = time.thread_time_ns()
        ok = s.do_step(values[1], values[2])
        cpu_ns = time.thread_time_ns() - c0
        return msg.STEP_REPLY.pack(STEP | REPLY, self._status(ok), cpu_ns, *_OUTPUTS.get(s, self.plain))

    def _reset(self, data: bytes) -> bytes:
        self.slave, self.initialized = self._new_slave(), False
        return msg.status_reply(RESET | REPLY, OK)

    def _terminate(self, data: bytes) -> bytes:
        self.slave.terminate()
        return msg.status_reply(TERMINATE | REPLY, OK)

    def _get_state(self, data: bytes) -> bytes:
        state = self.slave._get_fmu_state()
        if state.refused:
            return msg.status_reply(GET_STATE | REPLY, ERROR, msg.blob(b""))
        return msg.status_reply(GET_STATE | REPLY, OK, msg.blob(self.slave._fmu_state_to_bytes(state)))

    def _set_state(self, data: bytes) -> bytes:
        r = msg.Reader(data)
        blob = r.blob()
        r.done()
        s = self.slave
        state = s._fmu_state_from_bytes(blob)
        s._set_fmu_state(state)
        status = ERROR if state.refused else OK
        return msg.ALL_VALUES.pack(SET_STATE | REPLY, status, *_PARAMS.get(s), *_INPUTS.get(s), *_OUTPUTS.get(s, self.plain))

    def _free(self, data: bytes) -> None:
        self.slave = None
        return None

    def _poll(self) -> None:
        """Watch the socket for the next request for up to ``poll_s`` without sleeping: an idle core
        takes tens of microseconds to wake, a watching one none (the next request is read either way)."""
        sock, deadline = self.link.sock, time.perf_counter() + self.poll_s
        while not select.select((sock,), (), (), 0)[0] and time.perf_counter() < deadline:
            pass

    _HANDLERS = {INSTANTIATE: _instantiate, INITIALIZE: _initialize, STEP: _step, RESET: _reset, TERMINATE: _terminate,
                 GET_STATE: _get_state, SET_STATE: _set_state, FREE: _free}

    # -- the loop --------------------------------------------------------------------------------
    def serve(self) -> None:
        """Requests until FREE or the client leaves; a message it cannot read is answered REFUSED."""
        while True:
            if self.poll_s:
                self._poll()
            _apid, data = self.link.receive()
            try:
                reply = self.handle(data)
            except (msg.MessageError, ValueError, TypeError) as exc:  # a body the layout does not read
                log.warning("refused a request from the client: %s", exc)
                self.link.send(APID_OUT, bytes((REFUSED,)) + msg.text(str(exc)))
                continue
            self._events()
            if reply is None:
                return
            self.link.send(APID_OUT, reply)


def _handshake(link: PacketLink, token: bytes | None) -> str:
    """Greet, check the client's HELLO; returns the client's build, raises PacketRefused when refused."""
    nonce = secrets.token_bytes(16)
    link.send(APID_OUT, msg.greeting(GREETING, INTERFACE_DIGEST, nonce, token is not None, build_name()))
    _apid, data = link.receive()
    if data[0] != HELLO:
        raise PacketRefused(f"first request 0x{data[0]:02X}, expected HELLO")
    try:
        version, digest, client_proof, client_build = msg.read_hello(data)
    except msg.MessageError as exc:
        raise PacketRefused(f"unreadable HELLO: {exc}") from None
    reason = ""
    if version != PROTOCOL_VERSION or digest != INTERFACE_DIGEST:
        reason = (f"different builds: client '{client_build}' (protocol {version}, interface {digest.hex()[:12]}), "
                  f"target '{build_name()}' (protocol {PROTOCOL_VERSION}, interface {INTERFACE_DIGEST.hex()[:12]})")
    elif token is not None and not hmac.compare_digest(client_proof, proof(token, nonce)):
        reason = "not authenticated: the client's proof does not match this target's token (--token-file)"
    if reason:
        link.send(APID_OUT, msg.status_reply(HELLO | REPLY, ERROR, msg.text(reason)))
        raise PacketRefused(reason)
    link.send(APID_OUT, msg.status_reply(HELLO | REPLY, OK, msg.text("")))
    return client_build


def _tcp_options(sock: socket.socket) -> None:
    """No Nagle delay; keepalive probes, so that a client whose machine vanished is noticed within
    about two minutes (60 s idle, then 6 probes 10 s apart) instead of holding the target forever."""
    if sock.family not in (socket.AF_INET, socket.AF_INET6):
        return
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_KEEPALIVE, 1)
    for name, value in (("TCP_KEEPIDLE", 60), ("TCP_KEEPINTVL", 10), ("TCP_KEEPCNT", 6)):
        if hasattr(socket, name):
            sock.setsockopt(socket.IPPROTO_TCP, getattr(socket, name), value)


def serve_connection(sock: socket.socket, peer: str, token: bytes | None, *, idle_timeout_s: float | None = None,
                     handshake_timeout_s: float | None = HANDSHAKE_TIMEOUT_S, poll_s: float = 0.0) -> None:
    """One client, from greeting to FREE or to its leaving; never raises (what went wrong is logged).
    ``handshake_timeout_s``: how long the client may take to answer the greeting (None: no limit)."""
    _tcp_options(sock)
    link = PacketLink(sock, sends=PacketType.TM, apids_in=(APID_IN,))
    try:
        sock.settimeout(handshake_timeout_s)
        client = _handshake(link, token)
        log.info("client %s (%s) connected", peer, client)
        sock.settimeout(idle_timeout_s)
        Session(link, poll_s=poll_s).serve()
        log.info("client %s left", peer)
    except PacketRefused as exc:
        log.warning("refused %s: %s", peer, exc)
        try:
            link.send(APID_OUT, bytes((REFUSED,)) + msg.text(str(exc)))
        except LinkLost:
            pass
    except LinkLost as exc:
        log.info("client %s gone: %s", peer, exc)
    except Exception:  # noqa: BLE001 - the target stays up for the next client
        log.exception("client %s: internal error", peer)
    finally:
        link.close()


def parse_address(text: str, default_port: int = DEFAULT_PORT) -> tuple[str, int]:
    """``HOST:PORT``, ``tcp://HOST:PORT``, ``HOST`` or ``:PORT`` -> (host, port)."""
    s = text.strip()
    if s.startswith("tcp://"):
        s = s[6:]
    host, sep, port = s.rpartition(":")
    if not sep:
        host, port = s, str(default_port)
    host = host.strip("[]") or "127.0.0.1"
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"{text!r}: the port must be a number (write HOST:PORT, e.g. 127.0.0.1:{default_port})") from None
    if not 0 <= number <= 65535:
        raise ValueError(f"{text!r}: port {number} outside 0..65535")
    return host, number


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except (OSError, ValueError):
        return False


def listen(host: str, port: int) -> socket.socket:
    server = socket.create_server((host, port), reuse_port=False)
    return server


def refuse_busy(conn: socket.socket, peer: str, serving: str) -> None:
    """A client that comes while another is served: one REFUSED message saying so, then the close."""
    log.warning("refused %s: busy serving %s", peer, serving)
    link = PacketLink(conn, sends=PacketType.TM, apids_in=(APID_IN,))
    try:
        conn.settimeout(2.0)
        link.send(APID_OUT, bytes((REFUSED,)) + msg.text(f"busy: this target serves one client at a time, now {serving}"))
    except LinkLost:
        pass
    finally:
        link.close()


def serve_forever(server: socket.socket, token: bytes | None, *, idle_timeout_s: float | None, once: bool = False,
                  ready=None, poll_s: float = 0.0) -> None:
    """Serve clients one at a time, each in a thread of its own (``once``: only the first); a client
    that comes while another is served is refused at once, as busy."""
    if ready is not None:
        ready(server.getsockname())
    session: threading.Thread | None = None
    serving = ""
    while True:
        conn, addr = server.accept()
        peer = f"{addr[0]}:{addr[1]}"
        if session is not None and session.is_alive():
            refuse_busy(conn, peer, serving)
            continue
        serving = peer
        session = threading.Thread(target=serve_connection, args=(conn, peer, token), kwargs={"idle_timeout_s": idle_timeout_s, "poll_s": poll_s},
                                   name=f"client {peer}", daemon=True)
        session.start()
        if once:
            session.join()
            return


def _watch_parent(pid: int) -> None:
    """Exit when the process that started this target is gone (no orphans)."""
    def watch():
        while True:
            if os.getppid() != pid:
                os._exit(0)
            time.sleep(0.5)
    threading.Thread(target=watch, daemon=True, name="parent-watch").start()


def build_parser(parser: argparse.ArgumentParser | None = None) -> argparse.ArgumentParser:
    p = parser or argparse.ArgumentParser(prog="taff target", description=__doc__.split("\n\n")[0])
    p.add_argument("--listen", default=f"127.0.0.1:{DEFAULT_PORT}", metavar="HOST:PORT",
                   help=f"address to serve (default 127.0.0.1:{DEFAULT_PORT}; port 0: any free port, printed)")
    p.add_argument("--allow-remote", action="store_true", help="allow an address other than the loopback (needs --token-file)")
    p.add_argument("--token-file", type=Path, help="shared secret a client must prove it holds (HMAC-SHA256 of the greeting's nonce)")
    p.add_argument("--idle-timeout", type=float, default=0.0, metavar="S",
                   help="drop a client silent this long (s; default 0: never, a vanished client's machine is noticed by TCP keepalive "
                        "within about two minutes)")
    p.add_argument("--poll-ms", type=float, default=0.0, metavar="MS",
                   help="after each reply, watch for the next request this long without sleeping (ms; default 0). A dedicated "
                        "target computer can spend a core on it: the round trip loses the wake-up of an idle core (docs/hil.md)")
    p.add_argument("--once", action="store_true", help="serve one client, then exit")
    p.add_argument("--fd", type=int, help=argparse.SUPPRESS)  # a connected socket handed over by the standalone FMU
    p.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    p.add_argument("--quiet", action="store_true", help="log warnings only")
    return p


def run(args: argparse.Namespace) -> int:
    """The target's main loop from parsed arguments; returns the exit status."""
    logging.basicConfig(level=logging.WARNING if args.quiet else logging.INFO, format="taff target: %(message)s", stream=sys.stderr)
    try:
        token = read_token(args.token_file) if args.token_file else None
    except (OSError, ValueError) as exc:
        print(f"taff target: {exc}", file=sys.stderr)
        return 2
    idle = args.idle_timeout or None
    if args.fd is not None:
        if args.parent_pid:
            _watch_parent(args.parent_pid)
        sock = socket.socket(fileno=args.fd)
        serve_connection(sock, "the FMU", token, idle_timeout_s=None, handshake_timeout_s=None, poll_s=max(args.poll_ms, 0.0) / 1e3)
        return 0
    try:
        host, port = parse_address(args.listen)
    except ValueError as exc:
        print(f"taff target: {exc}", file=sys.stderr)
        return 2
    if not is_loopback(host):
        if not args.allow_remote or token is None:
            print(f"taff target: {host} is not a loopback address: serving it needs --allow-remote and --token-file "
                  "(a client must prove it holds the shared secret)", file=sys.stderr)
            return 2
    try:
        server = listen(host, port)
    except OSError as exc:
        print(f"taff target: cannot listen on {host}:{port}: {exc.strerror or exc}", file=sys.stderr)
        return 2

    def ready(address):
        print(f"taff target: serving tcp://{address[0]}:{address[1]} ({build_name()}){', token required' if token else ''}",
              file=sys.stderr, flush=True)
    try:
        serve_forever(server, token, idle_timeout_s=idle, once=args.once, ready=ready, poll_s=max(args.poll_ms, 0.0) / 1e3)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    return run(build_parser().parse_args(argv))


__all__ = ["DEFAULT_PORT", "Session", "build_parser", "is_loopback", "main", "parse_address", "proof", "read_token", "run", "serve_connection"]
