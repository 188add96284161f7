"""NMEA stream: what one step costs the caller (the ROS node's executor) with 20 clients, two of which never read,
for poulbot.monitor.nmea_server against the naive peer (one blocking sendall per client in the caller's thread,
as a simple SwisTrack-like server would do), and the steps per second the reading clients get.

    python test/bench/nmea_stream.py [--smoke] [--steps N]
"""
from __future__ import annotations

import argparse
import socket
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "src" / "poulbot"))

from poulbot.monitor.nmea import Particle, step_sentences  # noqa: E402
from poulbot.monitor.nmea_server import NmeaServer  # noqa: E402

READERS, STUCK, CHICKS = 18, 2, 30


def step(n: int):
    return step_sentences(n, [Particle(i, 10.0 * i, 5.0 * i, 0.01 * n, 0.1 * i, 0.01 * n) for i in range(CHICKS)])


def start_clients(port: int, steps: int):
    counts = [0] * READERS
    done = threading.Barrier(READERS + 1)

    def read(index: int) -> None:
        sock = socket.create_connection(("127.0.0.1", port))
        sock.settimeout(10.0)
        try:
            while counts[index] < steps:
                data = sock.recv(65536)
                if not data:
                    break
                counts[index] += data.count(b"$STEP_STOP")
        except OSError:
            pass
        sock.close()
        done.wait()

    stuck = []
    for _ in range(STUCK):
        s = socket.socket()
        s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        s.connect(("127.0.0.1", port))
        stuck.append(s)
    for index in range(READERS):
        threading.Thread(target=read, args=(index,), daemon=True).start()
    return counts, done, stuck


def run_ours(steps: int) -> tuple[float, float, int]:
    with NmeaServer(port=0, write_timeout_s=1.0, send_buffer_bytes=16384) as server:
        counts, done, stuck = start_clients(server.port, steps)
        while server.stats().connected < READERS + STUCK:
            time.sleep(0.01)
        blocks = [step(n) for n in range(steps)]
        start = time.perf_counter()
        worst = caller_s = 0.0
        for block in blocks:
            t = time.perf_counter()
            server.broadcast(block)
            spent = time.perf_counter() - t
            worst, caller_s = max(worst, spent), caller_s + spent
            time.sleep(0.005)  # a paced caller (200 Hz, 20x the camera), not a flood
        try:
            done.wait(timeout=20.0)
        except threading.BrokenBarrierError:
            pass
        for s in stuck:
            s.close()
    return caller_s / steps, worst, min(counts)


def run_naive(steps: int, budget_s: float) -> tuple[float, float, int]:
    listener = socket.socket()
    listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    listener.bind(("127.0.0.1", 0))
    listener.listen(64)
    port = listener.getsockname()[1]
    accepted = []
    acceptor = threading.Thread(target=lambda: [accepted.append(listener.accept()[0])
                                                for _ in range(READERS + STUCK)], daemon=True)
    acceptor.start()
    counts, done, stuck = start_clients(port, steps)
    acceptor.join(10.0)
    for sock in accepted:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 16384)
        sock.settimeout(1.0)  # else the first stuck client blocks the caller for ever
    sent, worst = 0, 0.0
    start = time.perf_counter()
    for n in range(steps):
        data = b"".join(d for _, d in step(n))
        t = time.perf_counter()
        for sock in list(accepted):
            try:
                sock.sendall(data)
            except OSError:  # a timed-out sendall: the peer is given up, as ours does
                accepted.remove(sock)
                sock.close()
        worst = max(worst, time.perf_counter() - t)
        sent += 1
        if time.perf_counter() - start > budget_s:
            break
    caller_s = (time.perf_counter() - start) / sent
    for sock in accepted + stuck:
        sock.close()
    listener.close()
    return caller_s, worst, sent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="a few seconds")
    parser.add_argument("--steps", type=int, default=3000)
    args = parser.parse_args()
    steps = 300 if args.smoke else args.steps
    mean_s, worst_s, slowest = run_ours(steps)
    naive_mean_s, naive_worst_s, naive_sent = run_naive(steps, budget_s=10.0)
    print(f"{READERS} readers + {STUCK} stuck clients, {CHICKS} chicks per step, {steps} steps")
    print(f"  poulbot NmeaServer: caller {mean_s * 1e6:.0f} us/step (worst {worst_s * 1e3:.2f} ms), "
          f"slowest reader got {slowest} of {steps} steps")
    print(f"  naive blocking sendall: caller {naive_mean_s * 1e6:.0f} us/step (worst {naive_worst_s * 1e3:.0f} ms),"
          f" {naive_sent} steps sent")
    print(f"  worst caller stall, naive / ours: {naive_worst_s / worst_s:.0f}x")


if __name__ == "__main__":
    main()
