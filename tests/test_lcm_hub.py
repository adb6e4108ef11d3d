"""The LCM tcpq:// hub (dualarm_drake/bus/hub.py) against pydrake's real
tcpq client, DrakeLcm("tcpq://127.0.0.1:PORT"), and raw sockets speaking
(or breaking) the protocol of LCM's lcm_tcpq.c / TCPService.java.

Every hub runs as a subprocess on a free port (--port 0, its URL read from
its stdout); every socket is on 127.0.0.1. Waits are bounded (a missing
message fails the test instead of hanging it); nothing is timed.
"""

import argparse
import re
import select
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest
from pydrake.lcm import DrakeLcm

from dualarm_drake.bus import hub as hub_module
from dualarm_drake.bus.hub import (MAGIC_CLIENT, MAGIC_SERVER, MESSAGE_TYPE_PUBLISH,
                                   MESSAGE_TYPE_SUBSCRIBE, MESSAGE_TYPE_UNSUBSCRIBE,
                                   PROTOCOL_VERSION)

WAIT_S = 10.0   # the longest any expected message or close may take (a loaded host)


class HubProcess:
    def __init__(self, *extra):
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "dualarm_drake.bus.hub", "--port", "0", *extra],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        ready, _, _ = select.select([self.proc.stdout], [], [], 30.0)
        assert ready, "the hub printed no URL"
        self.url = self.proc.stdout.readline().strip()
        m = re.fullmatch(r"tcpq://127\.0\.0\.1:(\d+)", self.url)
        assert m, self.url
        self.port = int(m.group(1))

    def stop(self, sig=signal.SIGINT):
        """Signals the hub; returns (exit status, stderr, its counts)."""
        self.proc.send_signal(sig)
        _, err = self.proc.communicate(timeout=WAIT_S)
        lines = [ln for ln in err.splitlines() if "stopped" in ln]
        counts = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", lines[-1] if lines else "")}
        return self.proc.returncode, err, counts


@pytest.fixture
def hubs():
    started = []

    def start(*extra):
        h = HubProcess(*extra)
        started.append(h)
        return h
    yield start
    for h in started:
        if h.proc.poll() is None:
            h.proc.kill()
            h.proc.communicate()


def pump(lcms, done, what):
    """Handles the clients' subscriptions until done() holds."""
    end = time.monotonic() + WAIT_S
    while not done():
        assert time.monotonic() < end, f"timed out waiting for {what}"
        for lcm in lcms:
            lcm.HandleSubscriptions(5)


def settle(lcm, name):
    """Returns once the hub has applied every subscription `lcm` sent before:
    the hub reads each client's stream in order, so a message on a channel
    only `lcm` subscribes to, sent after them, comes back only after them."""
    got = []
    lcm.Subscribe(f"SETTLE_{name}", got.append)
    lcm.Publish(f"SETTLE_{name}", b"x")
    pump([lcm], lambda: got, f"SETTLE_{name}")


def frame(kind, channel: bytes, data: bytes | None = None) -> bytes:
    out = struct.pack(">II", kind, len(channel)) + channel
    return out if data is None else out + struct.pack(">I", len(data)) + data


class Raw:
    """A client on a plain socket: the protocol by hand."""

    def __init__(self, port, handshake=True, rcvbuf=None):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        if rcvbuf:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
        self.sock.settimeout(WAIT_S)
        self.sock.connect(("127.0.0.1", port))
        self.buf = b""
        if handshake:
            self.sock.sendall(struct.pack(">II", MAGIC_CLIENT, PROTOCOL_VERSION))
            assert self.read_exactly(8) == struct.pack(">II", MAGIC_SERVER, PROTOCOL_VERSION)

    def read_exactly(self, n):
        while len(self.buf) < n:
            chunk = self.sock.recv(1 << 16)
            assert chunk, "the hub closed the connection"
            self.buf += chunk
        out, self.buf = self.buf[:n], self.buf[n:]
        return out

    def read_message(self):
        """(channel, data) of the next PUBLISH frame."""
        kind, length = struct.unpack(">II", self.read_exactly(8))
        assert kind == MESSAGE_TYPE_PUBLISH
        channel = self.read_exactly(length)
        (size,) = struct.unpack(">I", self.read_exactly(4))
        return channel, self.read_exactly(size)

    def subscribe(self, regex: bytes):
        self.sock.sendall(frame(MESSAGE_TYPE_SUBSCRIBE, regex))

    def settle(self):
        self.subscribe(b"RAW_SETTLE")
        self.sock.sendall(frame(MESSAGE_TYPE_PUBLISH, b"RAW_SETTLE", b""))
        assert self.read_message() == (b"RAW_SETTLE", b"")

    def assert_closed_by_hub(self):
        """The hub closes the connection (what it sent before is read)."""
        try:
            while self.sock.recv(1 << 16):
                pass
        except ConnectionResetError:
            pass
        self.sock.close()


def test_each_matching_subscriber_gets_a_message_exactly_once(hubs):
    """Two DrakeLcm clients and a raw one on three channels: each message
    reaches every client with a matching subscription once (a client with
    two matching subscriptions included), never one without; a publisher
    subscribed to its own channel gets its message back (as LCM's
    TCPService); the frame on the wire is the one LCM's C client reads."""
    hub = hubs()
    a, b = DrakeLcm(hub.url), DrakeLcm(hub.url)
    got_a, got_b, got_b_any = [], [], []
    a.Subscribe("CH_A", got_a.append)
    b.Subscribe("CH_B", got_b.append)
    b.SubscribeMultichannel("CH_.*", lambda ch, m: got_b_any.append((ch, m)))
    settle(a, "a")
    settle(b, "b")
    raw = Raw(hub.port)
    raw.subscribe(b"CH_B")
    raw.subscribe(b"CH_[B-Z]")        # two regexes match CH_B: still one frame
    raw.settle()

    for i in range(3):
        a.Publish("CH_B", b"a->b %d" % i)   # a does not subscribe to CH_B
        b.Publish("CH_A", b"b->a %d" % i)
    a.Publish("CH_A", b"a->a")
    a.Publish("CH_C", b"nobody")            # only b's CH_.*
    pump([a, b], lambda: len(got_a) >= 4 and len(got_b_any) >= 8, "the messages")
    for lcm in (a, b):                       # anything extra would arrive now
        lcm.HandleSubscriptions(100)

    # each publisher's messages in its order (two publishers: any interleaving)
    assert [m for m in got_a if m.startswith(b"b->a")] == [b"b->a 0", b"b->a 1", b"b->a 2"]
    assert sorted(got_a) == [b"a->a", b"b->a 0", b"b->a 1", b"b->a 2"]
    assert got_b == [b"a->b 0", b"a->b 1", b"a->b 2"]
    assert sorted(got_b_any) == sorted(
        [("CH_B", b"a->b %d" % i) for i in range(3)] + [("CH_A", b"b->a %d" % i) for i in range(3)]
        + [("CH_A", b"a->a"), ("CH_C", b"nobody")])
    for i in range(3):
        assert raw.read_message() == (b"CH_B", b"a->b %d" % i)
    # CH_C matched CH_[B-Z], once; then raw's own message comes back to it
    # (it matches a raw subscription), byte for byte as it was sent.
    assert raw.read_message() == (b"CH_C", b"nobody")
    raw.sock.sendall(frame(MESSAGE_TYPE_UNSUBSCRIBE, b"CH_[B-Z]"))
    sent = frame(MESSAGE_TYPE_PUBLISH, b"CH_B", bytes(range(256)) * 3)
    raw.sock.sendall(frame(MESSAGE_TYPE_PUBLISH, b"CH_D", b"unsubscribed") + sent)
    assert raw.read_exactly(len(sent)) == sent     # CH_D no longer matches
    pump([b], lambda: len(got_b) >= 4, "raw's CH_B")
    assert got_b[-1] == bytes(range(256)) * 3

    del a, b          # (their unsubscribes reach the hub, not a closed port)
    code, err, counts = hub.stop()
    assert code == 130, err
    # published: 2 settles, the 8 above, RAW_SETTLE, CH_D, raw's CH_B;
    # forwarded to a: its settle, 4; to b: its settle, the 8 above (CH_B
    # once though two subscriptions match), CH_D, raw's CH_B; to raw:
    # RAW_SETTLE, 3 on CH_B, CH_C, its own CH_B.
    assert counts == {"clients": 3, "published": 13, "forwarded": 5 + 11 + 6,
                      "dropped": 0, "malformed": 0, "refused": 0}, err


def test_garbage_closes_only_its_sender(hubs):
    """Wrong magic, an unknown type, a channel or data length over the
    bounds, an invalid regex, a frame cut short: each closes that client,
    is counted once, and is never forwarded, while two DrakeLcm clients keep
    exchanging messages between every one. A client that connects and sends
    nothing is no protocol error."""
    hub = hubs("--max-message-bytes", "1000")
    a, b = DrakeLcm(hub.url), DrakeLcm(hub.url)
    got_a, got_b = [], []
    a.Subscribe("CH_A", got_a.append)
    b.Subscribe("CH_B", got_b.append)
    settle(a, "a")
    settle(b, "b")

    def exchange(k):
        a.Publish("CH_B", b"to b %d" % k)
        b.Publish("CH_A", b"to a %d" % k)
        pump([a, b], lambda: len(got_a) > k and len(got_b) > k, f"exchange {k}")

    exchange(0)
    garbage = [
        (False, struct.pack(">II", 0xDEADBEEF, PROTOCOL_VERSION)),            # wrong magic
        (True, struct.pack(">II", 7, 4) + b"CH_A"),                            # unknown type
        (True, struct.pack(">II", MESSAGE_TYPE_PUBLISH, 0x7FFFFFFF)),          # huge channel
        (True, struct.pack(">II", MESSAGE_TYPE_PUBLISH, 4) + b"CH_A"
         + struct.pack(">I", 1001) + b"x" * 1001),                             # data over 1000
        (True, frame(MESSAGE_TYPE_SUBSCRIBE, b"CH_(")),                        # invalid regex
        (True, frame(MESSAGE_TYPE_SUBSCRIBE, b"X" * 257)),                     # regex too long
        (True, b"".join(frame(MESSAGE_TYPE_SUBSCRIBE, b"S%d" % k)
                        for k in range(hub_module.MAX_SUBSCRIPTIONS + 1))),   # too many
    ]
    for k, (handshake, junk) in enumerate(garbage, start=1):
        bad = Raw(hub.port, handshake=handshake)
        bad.sock.sendall(junk)
        bad.assert_closed_by_hub()
        exchange(k)
    # A frame cut short: the header and half the data, then the stream ends.
    cut = Raw(hub.port)
    cut.sock.sendall(frame(MESSAGE_TYPE_PUBLISH, b"CH_A", b"y" * 100)[:-50])
    cut.sock.close()
    silent = socket.create_connection(("127.0.0.1", hub.port), timeout=WAIT_S)
    silent.close()
    exchange(len(garbage) + 1)
    a.HandleSubscriptions(100)

    n = len(garbage) + 2
    assert got_a == [b"to a %d" % k for k in range(n)]    # no junk on CH_A
    assert got_b == [b"to b %d" % k for k in range(n)]
    del a, b          # (their unsubscribes reach the hub, not a closed port)
    code, err, counts = hub.stop()
    assert code == 130, err
    assert counts == {"clients": 2 + len(garbage) + 2, "published": 2 + 2 * n,
                      "forwarded": 2 + 2 * n, "dropped": 0,
                      "malformed": len(garbage) + 1, "refused": 0}, err
    assert len(re.findall(r"^\[lcm-hub\] client .*: closed$", err, re.M)) == len(garbage) + 1, err
    for why in ("bad magic 0xdeadbeef", "unknown message type 7", "channel of 2147483647 bytes",
                "message of 1001 bytes", "invalid subscription regex", "regex of 257 bytes",
                "over 4096 subscriptions", "stream ended inside a frame (66 bytes)"):
        assert why in err, (why, err)


def test_a_client_that_does_not_read_loses_messages_not_the_hub(hubs):
    """A subscriber that does not read (a small receive buffer) while 300
    messages of 60 kB go out (18 MB, more than the kernel buffers and the
    hub's queue of 2 x --max-message-bytes hold): the reading subscriber
    gets all of them, in order; the stalled one's are counted dropped, and
    when it reads at last it gets whole frames, in order, a subsequence of
    those sent, then the marker published after them all."""
    hub = hubs("--max-message-bytes", "65536")
    a, b = DrakeLcm(hub.url), DrakeLcm(hub.url)
    got = []
    b.Subscribe("BIG", got.append)
    settle(b, "b")
    stalled = Raw(hub.port, rcvbuf=4096)
    stalled.subscribe(b"BIG")
    stalled.settle()
    n, size = 300, 60_000
    payloads = [struct.pack(">I", k) * (size // 4) for k in range(n)]
    for k, p in enumerate(payloads):
        a.Publish("BIG", p)
        pump([b], lambda: len(got) > k, f"message {k}")
    assert got == payloads

    # It reads now. Markers go out until one fits its queue: the frames
    # before the first it reads are every BIG frame the hub queued for it.
    indices, markers = [], 0
    while True:
        a.Publish("BIG", b"END")
        markers += 1
        channel, data = stalled.read_message()
        assert channel == b"BIG"
        if data == b"END":
            break
        (k,) = struct.unpack_from(">I", data)
        assert data == payloads[k]
        indices.append(k)
    assert indices == sorted(set(indices)) and 0 < len(indices) < n
    settle(a, "a")    # the hub has relayed every marker a sent

    del a, b
    code, err, counts = hub.stop(signal.SIGTERM)
    assert code == 130, err
    assert counts["dropped"] >= n - len(indices), err   # what never reached it
    assert counts["forwarded"] + counts["dropped"] == 3 + 2 * (n + markers), err
    assert counts["malformed"] == 0 and "does not read" in err, err


def test_connections_over_the_limit_are_refused(hubs):
    """MAX_CLIENTS connections are served; one more is closed at once (no
    server handshake), counted refused; the others keep their service."""
    hub = hubs()
    clients = [Raw(hub.port) for _ in range(hub_module.MAX_CLIENTS)]
    extra = Raw(hub.port, handshake=False)
    assert extra.sock.recv(8) == b""
    clients[0].settle()
    clients[-1].settle()
    code, err, counts = hub.stop()
    assert code == 130, err
    assert counts["clients"] == hub_module.MAX_CLIENTS + 1 and counts["refused"] == 1, err
    # RAW_SETTLE: to the first client, then to both
    assert counts["malformed"] == 0 and counts["forwarded"] == 3, err


def test_duration_quiet_and_sigterm(hubs):
    """--duration ends the hub with exit 0 and its counts line; --quiet
    leaves stderr empty (the URL still printed); SIGTERM exits 130."""
    hub = hubs("--duration", "0.5")
    _, err = hub.proc.communicate(timeout=WAIT_S)
    assert hub.proc.returncode == 0, err
    assert re.fullmatch(r"\[lcm-hub\] stopped \(duration\) after \d+\.\d s: clients=0 "
                        r"published=0 forwarded=0 dropped=0 malformed=0 refused=0\n", err), err
    hub = hubs("--quiet")
    code, err, _ = hub.stop(signal.SIGTERM)
    assert (code, err) == (130, "")


@pytest.mark.parametrize("argv, message", [
    (["--port", "70000"], "--port 70000: must be an integer in 0..65535"),
    (["--port", "-1"], "--port -1: must be an integer in 0..65535"),
    (["--host", "example.com"], "--host 'example.com': must be an IPv4 address"),
    (["--duration", "0"], "--duration 0: must be a finite number of seconds > 0"),
    (["--duration", "nan"], "--duration nan: must be a finite number of seconds > 0"),
    (["--max-message-bytes", "0"], "--max-message-bytes 0: must be in 1..268435456"),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys):
    assert hub_module._module_main(argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.startswith(f"dualarm-sim: error: {message}") and err.count("\n") == 1


def test_a_port_in_use_is_refused_in_one_line(capsys):
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        assert hub_module._module_main(["--port", str(port)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    assert err.startswith(f"dualarm-sim: error: --port {port}: cannot listen on 127.0.0.1: "), err


def test_the_subcommand_refuses_bad_input_as_the_command_line_does(capsys):
    """main(args), as dualarm-sim calls it: one line, exit 2, no listener."""
    p = argparse.ArgumentParser()
    hub_module.add_arguments(p, None)
    assert hub_module.main(p.parse_args(["--port", "70000"])) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == ("dualarm-sim: error: --port 70000: must be an integer in "
                                 "0..65535 (0: a free port, printed)\n")
