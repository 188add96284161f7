"""The graph daemon, as ros2cli's: one background process per ROS graph (domain and DDS settings) that keeps a
participant in the graph, so that `poulbot node list|info`, `topic list|info` and `service list|find` answer
from a graph that has long been discovered, in a fraction of a second, instead of joining it anew each time.

    poulbot daemon start|stop|status

The first command that needs it starts it (and waits, that once, for its discovery to settle). It answers one
JSON request per connection on a Unix socket only its user can reach, named after the settings that decide
which graph a participant joins (ENVIRONMENT), so that a shell with another ROS_DOMAIN_ID or profile gets a
daemon of its own. A daemon that is gone (its socket left behind), of another version of this code, or that
does not answer is replaced or bypassed: the command then asks the graph itself, as with --no-daemon, and says
so. It exits after IDLE_EXIT_S without a request."""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

# The settings that decide which graph a participant joins, and how.
ENVIRONMENT = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY",
               "RMW_IMPLEMENTATION", "FASTRTPS_DEFAULT_PROFILES_FILE", "ROS_SECURITY_ENABLE",
               "ROS_SECURITY_KEYSTORE", "ROS_SECURITY_ENCLAVE_OVERRIDE")
IDLE_EXIT_S = 3600.0  # a test session's daemon must not outlive it by long
START_TIMEOUT_S = 30.0  # the daemon's own start (imports, rclpy.init) on a loaded machine
REPLY_MARGIN_S = 10.0   # beyond the wait asked for: a daemon slower than this is taken as hung
STATUS_TIMEOUT_S = 3.0  # a daemon that takes longer to say its status is hung: it is replaced
SAMPLE_PERIOD_S = 0.2  # the graph watch: about 1 % of a core on a loaded machine
MAX_REQUEST_BYTES = 1 << 16


class DaemonUnavailable(RuntimeError):
    """The daemon could not be started or did not answer: the text says why."""


# ------------------------------------------------------------------------------------------ where, which one

def environment() -> dict[str, str]:
    values = {name: os.environ.get(name, "") for name in ENVIRONMENT}
    values["ROS_DOMAIN_ID"] = values["ROS_DOMAIN_ID"] or "0"
    return values


def code_version() -> str:
    """A daemon started by other code than this (an upgrade, a checkout switched) is replaced."""
    from poulbot.tooling import ros_graph

    digest = hashlib.sha256()
    for path in (Path(__file__), Path(ros_graph.__file__)):
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def socket_path(env: dict[str, str] | None = None) -> Path:
    env = environment() if env is None else env
    key = hashlib.sha256(json.dumps(env, sort_keys=True).encode()).hexdigest()[:12]
    base = Path(os.environ.get("XDG_RUNTIME_DIR") or "/tmp") / f"poulbot-daemon-{os.getuid()}"
    return base / f"domain{env['ROS_DOMAIN_ID']}-{key}.sock"


def _private_dir(path: Path) -> Path:
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    except OSError as error:
        raise DaemonUnavailable(f"cannot create the daemon's folder {path.parent}: {error.strerror}") from None
    if path.parent.stat().st_uid != os.getuid():
        raise DaemonUnavailable(f"{path.parent} belongs to another user: remove it, or set XDG_RUNTIME_DIR")
    return path


# ---------------------------------------------------------------------------------------------- the client

def request(message: dict, timeout_s: float, path: Path | None = None) -> dict:
    """One request and its reply; DaemonUnavailable if nobody listens, the reply does not come or is cut."""
    path = socket_path() if path is None else path
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as connection:
            connection.settimeout(timeout_s)
            connection.connect(str(path))
            connection.sendall(json.dumps(message).encode() + b"\n")
            reply = connection.makefile("rb").readline()
    except FileNotFoundError:
        raise DaemonUnavailable("no daemon is running") from None
    except ConnectionRefusedError:
        raise DaemonUnavailable(f"no daemon listens on {path} (a daemon that died left it)") from None
    except socket.timeout:
        raise DaemonUnavailable(f"the daemon did not answer within {timeout_s:g} s") from None
    except OSError as error:
        raise DaemonUnavailable(f"the daemon's connection failed: {error}") from None
    if not reply.endswith(b"\n"):
        raise DaemonUnavailable("the daemon closed the connection before answering (it died?)")
    try:
        answer = json.loads(reply)
    except ValueError:
        raise DaemonUnavailable(f"the daemon's answer is not JSON: {reply[:80]!r}") from None
    if not isinstance(answer, dict):
        raise DaemonUnavailable(f"the daemon's answer is not a JSON object: {reply[:80]!r}")
    if "error" in answer:
        raise DaemonUnavailable(f"the daemon refused the request: {answer['error']}")
    return answer


def status(timeout_s: float = STATUS_TIMEOUT_S) -> dict | None:
    """The running daemon's status, or None if there is none that answers."""
    try:
        return request({"op": "status"}, timeout_s)
    except DaemonUnavailable:
        return None


def _usable(found: dict | None) -> bool:
    return found is not None and found.get("version") == code_version() and found.get("environment") == environment()


def ensure_running() -> dict:
    """The status of a daemon of this code and graph, started (or replaced) first if need be."""
    import fcntl

    path = _private_dir(socket_path())
    found = status()
    if _usable(found):
        return found  # type: ignore[return-value]  # _usable checked it
    with open(path.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # concurrent first commands start one daemon
        found = status()
        if _usable(found):
            return found  # type: ignore[return-value]
        if found is not None or _daemon_pid(path) is not None:  # another version of the code, or hung: it goes
            stop(timeout_s=1.0)
        with contextlib.suppress(FileNotFoundError):
            path.unlink()  # a dead daemon's socket
        return _spawn(path)


def _spawn(path: Path) -> dict:
    log = open(path.with_suffix(".log"), "ab")
    process = subprocess.Popen([sys.executable, "-m", "poulbot.tooling.daemon", "serve"], stdin=subprocess.DEVNULL,
                               stdout=log, stderr=log, cwd="/", start_new_session=True)
    log.close()
    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        if process.poll() is not None:
            raise DaemonUnavailable(f"the daemon exited at start (status {process.returncode}); see "
                                    f"{path.with_suffix('.log')}")
        found = status(timeout_s=2.0)
        if found is not None:
            return found
        time.sleep(0.05)
    process.kill()
    raise DaemonUnavailable(f"the daemon did not start within {START_TIMEOUT_S:g} s; see {path.with_suffix('.log')}")


def stop(timeout_s: float = 5.0) -> bool:
    """Stop the daemon of this graph (asked, then SIGTERM, then SIGKILL); True if there was one."""
    path = socket_path()
    pid = _daemon_pid(path)
    with contextlib.suppress(DaemonUnavailable):
        answer = request({"op": "stop"}, timeout_s=min(timeout_s, 2.0), path=path)
        pid = pid if pid is not None or not _is_daemon(answer.get("stopped", -1)) else answer["stopped"]
    if pid is None:
        return False
    for signal_number in (15, 9):  # SIGTERM, then SIGKILL
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and _is_daemon(pid):
            time.sleep(0.05)
        if not _is_daemon(pid):
            break
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal_number)
    with contextlib.suppress(FileNotFoundError):
        path.unlink()
    return True


def _daemon_pid(path: Path) -> int | None:
    try:
        pid = int(path.with_suffix(".pid").read_text())
    except (OSError, ValueError):
        return None
    return pid if _is_daemon(pid) else None


def _is_daemon(pid: int) -> bool:
    """Whether `pid` is still a daemon process (not a pid reused by something else since, nor a zombie)."""
    try:
        command = Path(f"/proc/{pid}/cmdline").read_bytes()
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return b"poulbot.tooling.daemon" in command and state != "Z"


def query(name: str, arguments: dict, wait_s: float) -> tuple[object, bool]:
    """The daemon's answer to graph query `name` (ros_graph.QUERIES), once its discovery has settled (at most
    wait_s), and whether it had; a None answer (not found) is asked again until wait_s is over."""
    ensure_running()
    answer = request({"op": "query", "name": name, "arguments": arguments, "wait_s": wait_s},
                     timeout_s=wait_s + REPLY_MARGIN_S)
    return answer["result"], answer["settled"]


def graph_answer(args, name: str, **arguments):
    """Graph query `name`'s answer for a verb: from the daemon unless --no-daemon (or none can be reached, which is
    said), else from a fresh participant that waits for discovery to settle."""
    from poulbot.tooling.ros_graph import QUERIES, graph_session

    if not getattr(args, "no_daemon", False):
        try:
            return query(name, arguments, args.spin_time)[0]
        except DaemonUnavailable as error:
            print(f"poulbot: {error}; asking the graph directly (as with --no-daemon)", file=sys.stderr)
    with graph_session(args.spin_time) as graph:
        graph.wait_discovered()
        result = QUERIES[name](graph.node, **arguments)
        if result is None:  # e.g. a node that is starting: it may still come, within the spin time
            result = graph.wait_for(lambda: QUERIES[name](graph.node, **arguments))
        return result


# ---------------------------------------------------------------------------------------------- the daemon

class GraphDaemon:
    """A participant that watches the graph (DiscoveryWatch over discovery_signature, every SAMPLE_PERIOD_S) and
    answers requests on `path`, each in a thread of its own."""

    def __init__(self, path: Path):
        from poulbot.tooling.ros_context import private_node
        from poulbot.tooling.ros_graph import DiscoveryWatch

        self.path = path
        self.started = time.monotonic()
        # rmw keeps the graph up to date in its own threads: the node needs no executor, and the queries and the
        # watch share it under one lock.
        self._ros = private_node(f"_poulbot_daemon_{os.getpid()}", with_executor=False, enable_rosout=False)
        self.node = self._ros.node
        self.lock = threading.Lock()
        self.watch = DiscoveryWatch(self.started)
        self.settled = threading.Condition(self.lock)
        self.last_request = time.monotonic()
        self.stopping = threading.Event()
        self.version = code_version()

    def serve(self) -> None:
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
        listener.bind(str(self.path))
        os.chmod(self.path, 0o600)
        listener.listen(64)
        listener.settimeout(SAMPLE_PERIOD_S)
        self.path.with_suffix(".pid").write_text(str(os.getpid()))
        threading.Thread(target=self._watch, name="graph-watch", daemon=True).start()
        try:
            while not self.stopping.is_set() and time.monotonic() - self.last_request < IDLE_EXIT_S:
                try:
                    connection, _ = listener.accept()
                except socket.timeout:
                    continue
                threading.Thread(target=self._answer, args=(connection,), daemon=True).start()
        finally:
            listener.close()
            self._remove_own_files()
            self._ros.close()

    def _remove_own_files(self) -> None:
        # Only if they are still this daemon's (a replacement may have taken the name).
        with contextlib.suppress(OSError, ValueError):
            if int(self.path.with_suffix(".pid").read_text()) == os.getpid():
                self.path.with_suffix(".pid").unlink()
                self.path.unlink()

    def _watch(self) -> None:
        from poulbot.tooling.ros_graph import discovery_signature

        while not self.stopping.is_set():
            with self.lock:
                now = time.monotonic()
                self.watch.observe(discovery_signature(self.node), now)
                if self.watch.settled(now):
                    self.settled.notify_all()
            time.sleep(SAMPLE_PERIOD_S)

    def _answer(self, connection: socket.socket) -> None:
        with connection:
            try:
                connection.settimeout(5.0)
                line = connection.makefile("rb").readline(MAX_REQUEST_BYTES)
                reply = self.handle(json.loads(line))
            except (ValueError, KeyError, TypeError) as error:
                reply = {"error": f"{type(error).__name__}: {error}"}
            except OSError:
                return  # the client went away
            with contextlib.suppress(OSError):
                connection.sendall(json.dumps(reply).encode() + b"\n")

    def handle(self, message: dict) -> dict:
        self.last_request = time.monotonic()
        if message["op"] == "status":
            return self.status()
        if message["op"] == "stop":
            self.stopping.set()
            return {"stopped": os.getpid()}
        if message["op"] == "query":
            return self.query(message["name"], message.get("arguments", {}), float(message.get("wait_s", 5.0)))
        raise KeyError(f"unknown op {message['op']!r}")

    def status(self) -> dict:
        from poulbot.tooling.ros_graph import node_names

        with self.lock:
            return {"pid": os.getpid(), "version": self.version, "environment": environment(),
                    "uptime_s": time.monotonic() - self.started, "settled": self.watch.settled(time.monotonic()),
                    "nodes": len(node_names(self.node)), "socket": str(self.path)}

    def query(self, name: str, arguments: dict, wait_s: float) -> dict:
        from poulbot.tooling.ros_graph import QUERIES

        function = QUERIES[name]
        deadline = time.monotonic() + max(0.0, wait_s)
        with self.lock:
            while True:
                settled = self.watch.settled(time.monotonic())
                result = function(self.node, **arguments) if settled else None
                remaining = deadline - time.monotonic()
                if result is not None or remaining <= 0:
                    break
                self.settled.wait(timeout=min(remaining, SAMPLE_PERIOD_S * 2))
            if result is None:
                result = function(self.node, **arguments)
        return {"result": result, "settled": settled}


def serve() -> int:
    path = _private_dir(socket_path())
    try:
        daemon = GraphDaemon(path)
    except Exception as error:  # noqa: BLE001 - said in the log, which the client names
        print(f"poulbot daemon: cannot join the graph: {type(error).__name__}: {error}", file=sys.stderr)
        return 1
    print(f"poulbot daemon {os.getpid()} on {path} ({environment()})", file=sys.stderr, flush=True)
    daemon.serve()
    return 0


# ------------------------------------------------------------------------------------------------ the verbs

def cmd_daemon(args) -> int:
    if args.daemon_verb == "stop":
        print("The daemon has been stopped" if stop() else "There is no daemon running")
        return 0
    if args.daemon_verb == "start":
        running = status() is not None
        try:
            started = ensure_running()
        except DaemonUnavailable as error:
            print(f"poulbot daemon start: {error}", file=sys.stderr)
            return 1
        print(f"The daemon is {'already ' if running else ''}running (pid {started['pid']})")
        return 0
    found = status()
    if found is None:
        print("The daemon is not running")
        return 1
    state = "settled" if found["settled"] else "still discovering"
    stale = "" if _usable(found) else " (of other code: the next command replaces it)"
    print(f"The daemon is running{stale}: pid {found['pid']}, domain {found['environment']['ROS_DOMAIN_ID']}, "
          f"up {found['uptime_s']:.1f} s, {found['nodes']} nodes, graph {state}\nsocket {found['socket']}")
    return 0


def add_verbs(verbs) -> None:
    daemon = verbs.add_parser("daemon", help="the graph daemon that answers node/topic/service list and info "
                              "(like `ros2 daemon`)", description=__doc__,
                              formatter_class=__import__("argparse").RawDescriptionHelpFormatter)
    daemon.add_argument("daemon_verb", choices=("start", "stop", "status"), metavar="start|stop|status")
    daemon.set_defaults(handler=cmd_daemon)


if __name__ == "__main__":
    if sys.argv[1:] != ["serve"]:
        sys.exit("usage: python -m poulbot.tooling.daemon serve (started by `poulbot daemon start`)")
    sys.exit(serve())
