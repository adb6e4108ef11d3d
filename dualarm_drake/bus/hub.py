"""Relay LCM messages between processes: a hub for LCM's tcpq:// transport.

    dualarm-sim lcm-hub [--port 7700] [--host 127.0.0.1] [--duration S] [--quiet]
    python -m dualarm_drake.bus.hub ...            (the same, before registration)

Clients connect with ``DrakeLcm("tcpq://127.0.0.1:PORT")`` (or any LCM
client's tcpq provider); every message a client publishes is sent once to
every client with a subscription whose regex matches the whole channel
name, the publisher included when it subscribes to its own channel (as LCM's
own hub, lcm.lcm.TCPService, does, and as udpm:// and memq:// deliver).

The wire protocol is LCM's (lcm/lcm_tcpq.c, the C client, and
lcm-java/lcm/lcm/TCPService.java, the Java hub; constants below), every
integer a big-endian uint32:

- on connecting, the hub sends MAGIC_SERVER, PROTOCOL_VERSION and the
  client sends MAGIC_CLIENT, its version (neither LCM side checks the
  version; this hub checks the client's magic only);
- then client frames: PUBLISH (type, channel length, channel, data length,
  data), SUBSCRIBE and UNSUBSCRIBE (type, regex length, regex); UNSUBSCRIBE
  removes one subscription with exactly that regex;
- the hub forwards a PUBLISH frame to its subscribers byte for byte (the
  frame the hub sends is the frame the client sent).

Why this hub and not LCM's: TCPService writes each message in five
unbuffered pieces with Nagle on, and LCM's C client writes its frames in
pieces too, so each piece waits for the peer's delayed ACK: 88 ms median
echo round trips between two pydrake processes through lcm.jar's hub on
this project's machine. This hub sets TCP_NODELAY on every client, re-arms
TCP_QUICKACK (Linux) after every read so that the client's pieces are
acknowledged at once (and reads again at once: the rest has usually come),
and writes every message with one send of the whole frame
(scripts/bench_lcm_hub.py measures the round trip, and the hub with
TCP_QUICKACK off).

Untrusted input: a bad magic, an unknown message type, a channel over
MAX_CHANNEL_BYTES, a regex over MAX_REGEX_BYTES or that does not compile,
over MAX_SUBSCRIPTIONS subscriptions, data over --max-message-bytes, a
stream that ends inside a frame, or no handshake within
HANDSHAKE_TIMEOUT_S closes that client only (counted as malformed, one
line on stderr); connections beyond MAX_CLIENTS are closed at once
(counted as refused). A client that does not read is never
waited for: its frames queue up to 2 x --max-message-bytes, beyond which
the messages to it are dropped (counted), whole frames only, so its stream
stays well-formed. Not guarded: a subscriber's regex is matched with
Python's re, and a pathological one (nested quantifiers) can stall the hub;
hence the hub binds the loopback address unless --host says otherwise, and
any other address exposes an UNAUTHENTICATED bus that anyone who can reach
the port may publish on, listen to, and stall.

Standard output: one line once the hub listens, its URL
(``tcpq://127.0.0.1:PORT``; --port 0 picks a free port). Standard error,
unless --quiet: the malformed clients and drops as they happen, and on
stopping one line of counts. Exit status: 0 after --duration, 130 on
SIGINT or SIGTERM (the command line's "interrupted"), 2 bad input.
"""

from __future__ import annotations

import argparse
import ipaddress
import math
import re
import selectors
import signal
import socket
import struct
import sys
import threading
import time

# lcm/lcm_tcpq.c and lcm-java/lcm/lcm/TCPProvider.java (lcm-proj/lcm).
MAGIC_SERVER = 0x287617FA      # first word sent by the server
MAGIC_CLIENT = 0x287617FB      # first word sent by the client
PROTOCOL_VERSION = 0x0100
MESSAGE_TYPE_PUBLISH = 1
MESSAGE_TYPE_SUBSCRIBE = 2
MESSAGE_TYPE_UNSUBSCRIBE = 3

#: LCM's udpm:// refuses channels over 63 bytes (LCM_MAX_CHANNEL_NAME_LENGTH
#: in lcm.h); tcpq:// checks nothing, so this bound is the hub's own.
MAX_CHANNEL_BYTES = 256
MAX_REGEX_BYTES = 256
MAX_SUBSCRIPTIONS = 4096        # per client
#: LCM_MAX_MESSAGE_SIZE in lcm.h (1 << 28): the largest --max-message-bytes.
LCM_MAX_MESSAGE_SIZE = 1 << 28
DEFAULT_MAX_MESSAGE_BYTES = 4 << 20
DEFAULT_PORT = 7700             # LCM's tcpq default (TCPProvider.DEFAULT_PORT)
MAX_CLIENTS = 64
HANDSHAKE_TIMEOUT_S = 5.0
#: Distinct channels whose subscription match a client remembers.
MATCH_CACHE_SIZE = 1024
#: Log lines of each kind (malformed, dropping) before they are only counted.
MAX_LOG_LINES = 20
RECV_BYTES = 1 << 18
#: Linux's TCP_QUICKACK (netinet/tcp.h), where Python does not name it.
TCP_QUICKACK = getattr(socket, "TCP_QUICKACK", 12 if sys.platform.startswith("linux") else None)

_HEADER = struct.Struct(">II")
_U32 = struct.Struct(">I")
_TYPES = (MESSAGE_TYPE_PUBLISH, MESSAGE_TYPE_SUBSCRIBE, MESSAGE_TYPE_UNSUBSCRIBE)
_WAKE = object()   # the selector key of the wake-up socket (stop())


class Malformed(Exception):
    """A client's bytes are not the tcpq protocol (the message says how)."""


class _Client:
    __slots__ = ("sock", "name", "inbuf", "outbuf", "greeted", "deadline", "subs",
                 "matches", "closed", "dropping")

    def __init__(self, sock, name, deadline):
        self.sock, self.name, self.deadline = sock, name, deadline
        self.inbuf, self.outbuf = bytearray(), bytearray()
        self.greeted = False          # its MAGIC_CLIENT and version have arrived
        self.subs = []                # [(regex bytes, compiled)], in subscription order
        self.matches = {}             # channel -> whether a subscription matches it
        self.closed = self.dropping = False

    def wants(self, channel: bytes) -> bool:
        hit = self.matches.get(channel)
        if hit is None:
            hit = any(p.fullmatch(channel) is not None for _, p in self.subs)
            if len(self.matches) >= MATCH_CACHE_SIZE:
                self.matches.clear()
            self.matches[channel] = hit
        return hit


class Hub:
    """The hub's listening socket, clients and counts; serve() runs it.

    Counts: ``clients`` connections accepted, ``published`` PUBLISH frames
    received, ``forwarded`` frames queued whole to a subscriber, ``dropped``
    frames not queued because that subscriber's queue was full,
    ``malformed`` clients closed for breaking the protocol, ``refused``
    connections over MAX_CLIENTS.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT,
                 max_message_bytes: int = DEFAULT_MAX_MESSAGE_BYTES, quiet: bool = False):
        self.max_message_bytes = max_message_bytes
        self.max_pending = 2 * (max_message_bytes + 12 + MAX_CHANNEL_BYTES)
        self.quiet = quiet
        self.counts = dict.fromkeys(
            ("clients", "published", "forwarded", "dropped", "malformed", "refused"), 0)
        self._logged = {"malformed": 0, "dropping": 0}
        self._clients: list[_Client] = []
        self._listener = socket.create_server((host, port), backlog=MAX_CLIENTS)
        self._listener.setblocking(False)
        self.host, self.port = self._listener.getsockname()[:2]
        self._sel = selectors.DefaultSelector()
        self._sel.register(self._listener, selectors.EVENT_READ, None)
        self._wake_r, self._wake_w = socket.socketpair()
        for s in (self._wake_r, self._wake_w):
            s.setblocking(False)
        self._sel.register(self._wake_r, selectors.EVENT_READ, _WAKE)
        self._stop_reason = None

    @property
    def url(self) -> str:
        return f"tcpq://{self.host}:{self.port}"

    def stop(self, reason: str = "stop") -> None:
        """Ends serve() (from a signal handler or another thread)."""
        self._stop_reason = reason
        try:
            self._wake_w.send(b"\0")
        except OSError:
            pass

    def serve(self, duration: float | None = None, ready=None) -> str:
        """Relays until stop() or `duration` seconds; returns why it stopped
        ("duration", "SIGINT", ...). In the main thread SIGINT and SIGTERM
        call stop(), from before ready() (if given) is called."""
        previous = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(
                    sig, lambda signum, _frame: self.stop(signal.Signals(signum).name))
        end = None if duration is None else time.monotonic() + duration
        try:
            if ready is not None:
                ready()
            while self._stop_reason is None:
                now = time.monotonic()
                if end is not None and now >= end:
                    self._stop_reason = "duration"
                    break
                self._expire_handshakes(now)
                timeout = 1.0 if end is None else min(1.0, end - now)
                for key, events in self._sel.select(timeout):
                    if key.data is None:
                        self._accept()
                    elif key.data is _WAKE:
                        try:
                            self._wake_r.recv(64)
                        except OSError:
                            pass
                    else:
                        c = key.data
                        if events & selectors.EVENT_WRITE and not c.closed:
                            self._flush(c)
                        if events & selectors.EVENT_READ and not c.closed:
                            self._read(c)
        finally:
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            self.close()
        return self._stop_reason

    def close(self) -> None:
        for c in list(self._clients):
            self._drop_client(c)
        for s in (self._listener, self._wake_r, self._wake_w):
            try:
                self._sel.unregister(s)
            except (KeyError, ValueError):
                pass
            s.close()
        self._sel.close()

    def summary(self) -> str:
        return " ".join(f"{k}={v}" for k, v in self.counts.items())

    # -- connections ---------------------------------------------------------

    def _log(self, kind: str, line: str) -> None:
        self._logged[kind] += 1
        if self.quiet or self._logged[kind] > MAX_LOG_LINES:
            return
        if self._logged[kind] == MAX_LOG_LINES:
            line += f" (further {kind} lines are only counted)"
        print(f"[lcm-hub] {line}", file=sys.stderr, flush=True)

    def _accept(self) -> None:
        while True:
            try:
                sock, addr = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError:           # e.g. out of file descriptors: try again later
                return
            self.counts["clients"] += 1
            if len(self._clients) >= MAX_CLIENTS:
                self.counts["refused"] += 1
                self._log("malformed", f"client {addr[0]}:{addr[1]}: refused, already "
                                       f"{MAX_CLIENTS} clients")
                sock.close()
                continue
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            c = _Client(sock, f"{addr[0]}:{addr[1]}", time.monotonic() + HANDSHAKE_TIMEOUT_S)
            self._clients.append(c)
            self._sel.register(sock, selectors.EVENT_READ, c)
            self._send(c, _HEADER.pack(MAGIC_SERVER, PROTOCOL_VERSION), count=False)

    def _drop_client(self, c: _Client) -> None:
        if c.closed:
            return
        c.closed = True
        try:
            self._sel.unregister(c.sock)
        except (KeyError, ValueError):
            pass
        c.sock.close()
        self._clients.remove(c)

    def _malformed(self, c: _Client, why: str) -> None:
        self.counts["malformed"] += 1
        self._log("malformed", f"client {c.name}: {why}: closed")
        self._drop_client(c)

    def _expire_handshakes(self, now: float) -> None:
        for c in [c for c in self._clients if not c.greeted and now > c.deadline]:
            self._malformed(c, f"no handshake within {HANDSHAKE_TIMEOUT_S:g} s")

    # -- reading -------------------------------------------------------------

    def _read(self, c: _Client) -> None:
        """Reads what `c` sent and handles its whole frames. LCM's C client
        writes a frame in pieces with Nagle on: all but the first wait for
        the ACK of the first, which the re-armed TCP_QUICKACK sends at once,
        and over loopback the rest is often here before setsockopt returns;
        then it is read now, not one select later."""
        for attempt in range(2):
            try:
                data = c.sock.recv(RECV_BYTES)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                self._drop_client(c)
                return
            if TCP_QUICKACK is not None:
                try:   # Linux leaves quick-ACK mode by itself: re-armed after every read
                    c.sock.setsockopt(socket.IPPROTO_TCP, TCP_QUICKACK, 1)
                except OSError:
                    pass
            if not data:   # a connection that sent nothing at all is no protocol error
                if c.inbuf:
                    self._malformed(c, f"stream ended inside a frame ({len(c.inbuf)} bytes)")
                else:
                    self._drop_client(c)
                return
            c.inbuf += data
            try:
                self._parse(c)
            except Malformed as e:
                self._malformed(c, str(e))
                return
            if c.closed or not c.inbuf:
                return

    def _parse(self, c: _Client) -> None:
        buf = c.inbuf
        n, pos = len(buf), 0
        if not c.greeted:
            if n < 8:
                return
            magic, _version = _HEADER.unpack_from(buf, 0)
            if magic != MAGIC_CLIENT:
                raise Malformed(f"bad magic 0x{magic:08x} (a tcpq client sends "
                                f"0x{MAGIC_CLIENT:08x})")
            c.greeted, pos = True, 8
        while n - pos >= 8 and not c.closed:
            kind, length = _HEADER.unpack_from(buf, pos)
            if kind not in _TYPES:
                raise Malformed(f"unknown message type {kind}")
            if kind == MESSAGE_TYPE_PUBLISH:
                if length > MAX_CHANNEL_BYTES:
                    raise Malformed(f"channel of {length} bytes (at most {MAX_CHANNEL_BYTES})")
                if n - pos < 12 + length:
                    break
                (size,) = _U32.unpack_from(buf, pos + 8 + length)
                if size > self.max_message_bytes:
                    raise Malformed(f"message of {size} bytes (at most "
                                    f"{self.max_message_bytes}: --max-message-bytes)")
                end = pos + 12 + length + size
                if n < end:
                    break
                self._relay(bytes(buf[pos + 8:pos + 8 + length]), bytes(buf[pos:end]))
            else:
                if length > MAX_REGEX_BYTES:
                    raise Malformed(f"regex of {length} bytes (at most {MAX_REGEX_BYTES})")
                end = pos + 8 + length
                if n < end:
                    break
                self._subscription(c, kind, bytes(buf[pos + 8:end]))
            pos = end
        del buf[:pos]

    def _subscription(self, c: _Client, kind: int, regex: bytes) -> None:
        if kind == MESSAGE_TYPE_SUBSCRIBE:
            if len(c.subs) >= MAX_SUBSCRIPTIONS:
                raise Malformed(f"over {MAX_SUBSCRIPTIONS} subscriptions")
            try:
                pattern = re.compile(regex)
            except (re.error, OverflowError, RecursionError, ValueError) as e:
                raise Malformed(f"invalid subscription regex {regex[:40]!r}: {e}") from None
            c.subs.append((regex, pattern))
        else:   # one subscription with exactly this regex (as TCPService)
            for i, (r, _) in enumerate(c.subs):
                if r == regex:
                    del c.subs[i]
                    break
        c.matches.clear()

    # -- writing -------------------------------------------------------------

    def _relay(self, channel: bytes, frame: bytes) -> None:
        self.counts["published"] += 1
        for c in list(self._clients):
            if c.greeted and not c.closed and c.wants(channel):
                self._send(c, frame)

    def _send(self, c: _Client, frame: bytes, count: bool = True) -> None:
        """Queues `frame` whole for `c` (one send of it when nothing waits
        before it), or drops it if c's queue would exceed max_pending."""
        if c.outbuf:
            if len(c.outbuf) + len(frame) > self.max_pending:
                self.counts["dropped"] += 1
                if not c.dropping:
                    c.dropping = True
                    self._log("dropping", f"client {c.name}: does not read "
                                          f"({len(c.outbuf)} bytes queued): dropping messages")
                return
            c.outbuf += frame
        else:
            try:
                sent = c.sock.send(frame)
            except (BlockingIOError, InterruptedError):
                sent = 0
            except OSError:
                self._drop_client(c)
                return
            if sent < len(frame):
                c.outbuf += memoryview(frame)[sent:]
                self._sel.modify(c.sock, selectors.EVENT_READ | selectors.EVENT_WRITE, c)
        if count:
            self.counts["forwarded"] += 1

    def _flush(self, c: _Client) -> None:
        try:
            sent = c.sock.send(c.outbuf)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop_client(c)
            return
        del c.outbuf[:sent]
        if not c.outbuf:
            c.dropping = False
            self._sel.modify(c.sock, selectors.EVENT_READ, c)


# -- the command ---------------------------------------------------------------


def add_arguments(p, _scenario_args=None):
    """The subcommand takes no scenario: _scenario_args is not used."""
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help="TCP port (default: %(default)s, LCM's tcpq default; 0: a free port, "
                        "printed)")
    p.add_argument("--host", default="127.0.0.1",
                   help="IPv4 address to listen on (default: %(default)s; any other address "
                        "exposes an unauthenticated bus)")
    p.add_argument("--duration", type=float, default=None,
                   help="stop after this many seconds (default: run until SIGINT/SIGTERM)")
    p.add_argument("--max-message-bytes", type=int, default=DEFAULT_MAX_MESSAGE_BYTES,
                   help="largest message data accepted; a larger one closes its sender "
                        "(default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no log lines on stderr")


def _open(args) -> tuple[Hub | None, str | None]:
    """The listening hub args ask for, or the one-line reason they are refused."""
    if not 0 <= args.port <= 65535:
        return None, f"--port {args.port}: must be an integer in 0..65535 (0: a free port, printed)"
    try:
        ipaddress.IPv4Address(args.host)
    except ValueError:
        return None, f"--host {args.host!r}: must be an IPv4 address, e.g. 127.0.0.1"
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        return None, f"--duration {args.duration:g}: must be a finite number of seconds > 0"
    if not 1 <= args.max_message_bytes <= LCM_MAX_MESSAGE_SIZE:
        return None, (f"--max-message-bytes {args.max_message_bytes}: must be in "
                      f"1..{LCM_MAX_MESSAGE_SIZE} (LCM_MAX_MESSAGE_SIZE)")
    try:
        return Hub(args.host, args.port, args.max_message_bytes, args.quiet), None
    except OSError as e:
        return None, f"--port {args.port}: cannot listen on {args.host}: {e.strerror or e}"


def _serve(hub: Hub, args) -> int:
    def ready():   # once SIGINT and SIGTERM stop the hub cleanly
        print(hub.url, flush=True)
        if not args.quiet and not ipaddress.IPv4Address(args.host).is_loopback:
            print(f"[lcm-hub] warning: listening on {args.host}: an unauthenticated bus, "
                  "open to anyone who can reach the port", file=sys.stderr, flush=True)
    start = time.monotonic()
    why = hub.serve(args.duration, ready)
    if not args.quiet:
        print(f"[lcm-hub] stopped ({why}) after {time.monotonic() - start:.1f} s: "
              f"{hub.summary()}", file=sys.stderr, flush=True)
    return 0 if why == "duration" else 130


def main(args) -> int:
    """dualarm-sim lcm-hub. Bad input is refused as the command line refuses
    a scenario field (one line, exit 2), printed here rather than raised as
    ScenarioError, whose module loads Drake: the hub stays standard library."""
    hub, error = _open(args)
    if error is not None:
        print(f"dualarm-sim: error: {error}", file=sys.stderr)
        return 2
    return _serve(hub, args)


def _module_main(argv=None) -> int:
    """python -m dualarm_drake.bus.hub: the same command."""
    p = argparse.ArgumentParser(prog="dualarm-sim lcm-hub",
                                description=__doc__.strip().splitlines()[0])
    add_arguments(p)
    try:
        return main(p.parse_args(argv))
    except KeyboardInterrupt:   # before serve() handles SIGINT itself
        print("dualarm-sim: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(_module_main())
