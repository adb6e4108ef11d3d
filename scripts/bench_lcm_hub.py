"""Echo round trips between two pydrake processes through the LCM tcpq://
hub (dualarm_drake/bus/hub.py), against baselines measured in the same run.

This process publishes PING through DrakeLcm("tcpq://127.0.0.1:PORT") and
waits for the PONG another process's DrakeLcm publishes back with the same
bytes (each PONG is checked to be its PING's); wall time per round trip
(time.perf_counter_ns: latency is wall time, so the host's other tenants
show in it). Cases, interleaved in blocks so that the host's load falls on
all of them alike:

  - hub: the echo above, through the hub (two processes, two hops each way);
  - python_tcp: the same echo between two plain Python processes over one
    loopback TCP connection (TCP_NODELAY, one sendall per message): the
    floor of any two-process exchange over TCP from Python;
  - memq: DrakeLcm("memq://") in one process (a handler echoes PING on
    PONG): LCM's own dispatch cost, no socket at all;
  - hub_no_quickack (fewer round trips, --ablation-n): the hub with
    TCP_QUICKACK off, TCP_NODELAY and one send per message kept: what the
    quick ACKs buy against LCM's C client, which writes a frame in pieces.

Prints median, p99 and max in microseconds per case, and the ratios of the
hub's median to the baselines'; --json FILE writes them.

Usage: python scripts/bench_lcm_hub.py [--n 2000] [--size 256] [--block 250]
       [--ablation-n 100] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import select
import socket
import statistics
import struct
import subprocess
import sys
import time

# The echo processes (python -c): DrakeLcm, and plain TCP.
LCM_ECHO = """
import sys
from pydrake.lcm import DrakeLcm
lcm = DrakeLcm(sys.argv[1])
stop = []
lcm.Subscribe("PING", lambda m: lcm.Publish("PONG", m))
lcm.Subscribe("STOP", stop.append)
while not stop:
    lcm.HandleSubscriptions(1000)
"""
TCP_ECHO = """
import socket, struct, sys
s = socket.create_connection(("127.0.0.1", int(sys.argv[1])))
s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
buf = b""
while True:
    while len(buf) < 4 or len(buf) < 4 + struct.unpack_from(">I", buf)[0]:
        chunk = s.recv(1 << 16)
        if not chunk:
            sys.exit(0)
        buf += chunk
    n = 4 + struct.unpack_from(">I", buf)[0]
    s.sendall(buf[:n])
    buf = buf[n:]
"""
HUB_NO_QUICKACK = """
import sys
import dualarm_drake.bus.hub as hub
hub.TCP_QUICKACK = None
sys.exit(hub._module_main(sys.argv[1:]))
"""


def start_hub(code=None):
    cmd = ([sys.executable, "-m", "dualarm_drake.bus.hub"] if code is None
           else [sys.executable, "-c", code])
    proc = subprocess.Popen(cmd + ["--port", "0", "--quiet"], stdout=subprocess.PIPE, text=True)
    ready, _, _ = select.select([proc.stdout], [], [], 30.0)
    if not ready:
        proc.kill()
        raise SystemExit("the hub printed no URL")
    return proc, proc.stdout.readline().strip()


class LcmEcho:
    """This side of a DrakeLcm echo: publish PING, handle until its PONG."""

    def __init__(self, url):
        from pydrake.lcm import DrakeLcm
        self.lcm = DrakeLcm(url)
        self.got = []
        self.lcm.Subscribe("PONG", self.got.append)
        self.proc = None
        if not url.startswith("memq://"):
            self.proc = subprocess.Popen([sys.executable, "-c", LCM_ECHO, url])
        else:
            self.lcm.Subscribe("PING", lambda m: self.lcm.Publish("PONG", m))
        while not self.got:        # the echo is up once a PING comes back
            self.lcm.Publish("PING", b"hello")
            self.lcm.HandleSubscriptions(200)
        while self.lcm.HandleSubscriptions(200):   # the replies to the other hellos
            pass
        self.got.clear()

    def round_trip(self, data: bytes) -> int:
        start = time.perf_counter_ns()
        self.lcm.Publish("PING", data)
        while not self.got:
            self.lcm.HandleSubscriptions(1000)
        elapsed = time.perf_counter_ns() - start
        reply = self.got.pop()
        assert reply == data and not self.got, "a PONG that is not its PING's"
        return elapsed

    def close(self):
        if self.proc is not None:
            self.lcm.Publish("STOP", b"")
            self.proc.wait(timeout=30)
        del self.lcm     # its unsubscribes go out while the hub still listens


class TcpEcho:
    """The same echo over one plain loopback TCP connection."""

    def __init__(self):
        with socket.create_server(("127.0.0.1", 0)) as server:
            self.proc = subprocess.Popen([sys.executable, "-c", TCP_ECHO,
                                          str(server.getsockname()[1])])
            self.sock, _ = server.accept()
        self.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def round_trip(self, data: bytes) -> int:
        message = struct.pack(">I", len(data)) + data
        start = time.perf_counter_ns()
        self.sock.sendall(message)
        buf = b""
        while len(buf) < len(message):
            buf += self.sock.recv(1 << 16)
        elapsed = time.perf_counter_ns() - start
        assert buf == message, "an echo that is not its message"
        return elapsed

    def close(self):
        self.sock.close()
        self.proc.wait(timeout=30)


def stats(ns):
    us = sorted(t / 1000.0 for t in ns)
    return {"n": len(us), "median_us": statistics.median(us),
            "p99_us": us[min(len(us) - 1, int(0.99 * len(us)))], "max_us": us[-1]}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument("--n", type=int, default=2000, help="timed round trips per case")
    p.add_argument("--size", type=int, default=256, help="message bytes (>= 8)")
    p.add_argument("--block", type=int, default=250, help="round trips per interleaved block")
    p.add_argument("--warmup", type=int, default=100, help="untimed round trips per case")
    p.add_argument("--ablation-n", type=int, default=100,
                   help="round trips through the hub without TCP_QUICKACK (0: skip)")
    p.add_argument("--json", default=None, help="also write the figures here")
    args = p.parse_args(argv)
    if args.n < 1 or args.size < 8 or args.block < 1 or args.warmup < 0 or args.ablation_n < 0:
        p.error("--n, --block >= 1, --size >= 8, --warmup, --ablation-n >= 0")

    hub, url = start_hub()
    cases = {"hub": LcmEcho(url), "python_tcp": TcpEcho(), "memq": LcmEcho("memq://")}
    pad = bytes(args.size - 8)
    times = {name: [] for name in cases}
    seq = 0
    try:
        for name, case in cases.items():
            for _ in range(args.warmup):
                seq += 1
                case.round_trip(struct.pack(">Q", seq) + pad)
        while len(times["hub"]) < args.n:
            for name, case in cases.items():
                for _ in range(min(args.block, args.n - len(times[name]))):
                    seq += 1
                    times[name].append(case.round_trip(struct.pack(">Q", seq) + pad))
    finally:
        for case in cases.values():
            case.close()
        hub.terminate()
        hub.wait(timeout=30)
    if args.ablation_n:
        hub, url = start_hub(HUB_NO_QUICKACK)
        case = LcmEcho(url)
        try:
            times["hub_no_quickack"] = [case.round_trip(struct.pack(">Q", k) + pad)
                                        for k in range(args.ablation_n)]
        finally:
            case.close()
            hub.terminate()
            hub.wait(timeout=30)

    figures = {name: stats(ns) for name, ns in times.items()}
    hub_median = figures["hub"]["median_us"]
    figures["ratios"] = {f"hub_over_{b}": hub_median / figures[b]["median_us"]
                         for b in ("python_tcp", "memq")}
    if "hub_no_quickack" in figures:
        figures["ratios"]["no_quickack_over_hub"] = (figures["hub_no_quickack"]["median_us"]
                                                     / hub_median)
    print(f"{'case':<16} {'n':>5} {'median us':>10} {'p99 us':>10} {'max us':>10}")
    for name, f in figures.items():
        if name != "ratios":
            print(f"{name:<16} {f['n']:>5} {f['median_us']:>10.1f} {f['p99_us']:>10.1f} "
                  f"{f['max_us']:>10.1f}")
    for name, r in figures["ratios"].items():
        print(f"{name}: {r:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"size_bytes": args.size, **figures}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
