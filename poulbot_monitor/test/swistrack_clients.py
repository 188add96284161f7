"""TCP clients of the NMEA stream, run as a process of their own by the server-node tests; written without the
project's parser, the way SwisTrack's example clients read the stream (lines, split on commas, fixed positions).

    python swistrack_clients.py PORT --readers 18 --stuck 2 --duration 8 --out result.json
    python swistrack_clients.py PORT --record 20 --out stream.bin    (raw bytes of the first 20 whole steps)
"""
from __future__ import annotations

import argparse
import json
import socket
import threading
import time


def connect(port: int, timeout_s: float, receive_buffer: int | None = None) -> socket.socket:
    deadline = time.monotonic() + timeout_s
    while True:
        sock = socket.socket()
        if receive_buffer:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer)
        try:
            sock.connect(("127.0.0.1", port))
            return sock
        except ConnectionRefusedError:
            sock.close()
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def read_lines(sock: socket.socket):
    pending = b""
    while True:
        data = sock.recv(65536)
        if not data:
            return
        pending += data
        *lines, pending = pending.split(b"\n")
        yield from lines


def reader(port: int, duration_s: float, result: dict) -> None:
    sock = connect(port, 20.0)
    sock.settimeout(5.0)
    frames, stamps, particles, bad = [], [], 0, 0
    end = None
    try:
        for raw in read_lines(sock):
            line = raw.rstrip(b"\r").decode()
            body, _, check = line[1:].partition("*")
            value = 0
            for byte in body.encode():
                value ^= byte
            if check != f"{value:02X}":
                bad += 1
                continue
            fields = body.split(",")
            if fields[0] == "FRAMENUMBER":
                frames.append(int(fields[1]))
                stamps.append(time.monotonic())
                end = end or time.monotonic() + duration_s
            elif fields[0] == "PARTICLE":
                int(fields[1]), float(fields[2]), float(fields[3]), float(fields[4])  # id, x, y, orientation
                particles += 1
            if end is not None and time.monotonic() > end:
                break
    except (socket.timeout, OSError) as error:
        result["error"] = repr(error)
    sock.close()
    span = stamps[-1] - stamps[0] if len(stamps) > 1 else 0.0
    result.update(steps=len(frames), rate_hz=(len(frames) - 1) / span if span else 0.0,
                  gaps=sum(b - a != 1 for a, b in zip(frames, frames[1:])), particles=particles,
                  bad_checksums=bad)


def stuck(port: int, duration_s: float, result: dict) -> None:
    sock = connect(port, 20.0, receive_buffer=4096)
    time.sleep(duration_s)  # never reads while the others run
    sock.settimeout(1.0)
    received, closed = 0, False
    deadline = time.monotonic() + 5.0  # an open connection keeps streaming: give up on it then
    try:
        while time.monotonic() < deadline:
            chunk = sock.recv(65536)
            if not chunk:
                closed = True  # the server closed it
                break
            received += len(chunk)
    except socket.timeout:
        closed = False
    except OSError:
        closed = True  # reset by the server
    sock.close()
    result.update(bytes=received, closed_by_server=closed)


def record(port: int, steps: int) -> bytes:
    sock = connect(port, 20.0)
    sock.settimeout(20.0)
    data = b""
    while data.count(b"$STEP_STOP") < steps + 1:
        chunk = sock.recv(65536)
        if not chunk:
            break
        data += chunk
    sock.close()
    # From the first whole step on, to the end of the last whole one.
    start = data.find(b"$STEP_START")
    stop = data.rfind(b"$STEP_STOP")
    return data[start:data.find(b"\n", stop) + 1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("port", type=int)
    parser.add_argument("--readers", type=int, default=0)
    parser.add_argument("--stuck", type=int, default=0)
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--record", type=int, default=0, help="record this many whole steps")
    parser.add_argument("--out", required=True)
    args = parser.parse_args()
    if args.record:
        with open(args.out, "wb") as out:
            out.write(record(args.port, args.record))
        return
    results = {"readers": [{} for _ in range(args.readers)], "stuck": [{} for _ in range(args.stuck)]}
    threads = [threading.Thread(target=reader, args=(args.port, args.duration, r)) for r in results["readers"]]
    threads += [threading.Thread(target=stuck, args=(args.port, args.duration, r)) for r in results["stuck"]]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    with open(args.out, "w") as out:
        json.dump(results, out)


if __name__ == "__main__":
    main()
