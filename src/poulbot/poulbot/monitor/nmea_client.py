"""A blocking client of the NMEA stream for users' scripts:

    from poulbot.monitor.nmea_client import NmeaClient
    with NmeaClient("127.0.0.1", 3000) as client:
        client.subscribe("STEP_START", "FRAMENUMBER", "PARTICLE", "ROBOTID", "STEP_STOP")
        for step in client.steps():
            print(step.frame_number, [(p.id, p.x_m, p.y_m) for p in step.particles])

Sentences with a wrong checksum are dropped and counted in `client.parser.counts`. `client.emergency_stop()`
stops the robot (no token needed); `client.emergency_stop(False)` releases it after `client.authenticate(token)`."""
from __future__ import annotations

import socket
from typing import Iterator

from poulbot.monitor.nmea import Sentence, SentenceParser, Step, StepReader, sentence


class NmeaClient:
    def __init__(self, host: str = "127.0.0.1", port: int = 3000, timeout_s: float | None = 10.0,
                 order: str = "classic"):
        self.sock = socket.create_connection((host, port), timeout=timeout_s)
        self.parser = SentenceParser()
        self.reader = StepReader(order)
        self._pending: list[Sentence] = []

    def send(self, name: str, *fields) -> None:
        self.sock.sendall(sentence(name, *fields))

    def subscribe(self, *names: str) -> None:
        self.send("SUBSCRIBE", *names)

    def authenticate(self, token: str) -> None:
        self.send("AUTH", token)

    def emergency_stop(self, engage: bool = True) -> Sentence:
        """Engage (no token needed) or release (after `authenticate`) the behaviour node's emergency stop; returns
        the server's $OK or $ERROR (read `fields[0]` for an error's code)."""
        self.send("ESTOP", engage)
        return self.next_reply("ESTOP")

    def sentences(self) -> Iterator[Sentence]:
        """Every checked sentence until the server closes the connection (socket.timeout if it goes silent)."""
        while True:
            while self._pending:
                yield self._pending.pop(0)
            data = self.sock.recv(65536)
            if not data:
                return
            self._pending.extend(self.parser.feed(data))

    def next_reply(self, command: str) -> Sentence:
        """The next $OK or $ERROR (for `command`, or one without a command such as a refused line)."""
        for s in self.sentences():
            if (s.name == "OK" and s.fields[:1] == (command,)) or (s.name == "ERROR" and len(s.fields) > 1
                                                                 and s.fields[1] in (command, "")):
                return s
            self.reader.feed([s])
        raise ConnectionError(f"the server closed the connection before replying to ${command}")

    def steps(self) -> Iterator[Step]:
        for s in self.sentences():
            yield from self.reader.feed([s])

    def close(self) -> None:
        self.sock.close()

    def __enter__(self) -> "NmeaClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
