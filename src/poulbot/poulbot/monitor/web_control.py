"""What the web monitor's page may ask, without ROS: the requests it sends (parsed and refused with a reason),
the parameter panel built from the behaviour node's parameter descriptors (ranges shown, values checked before
they are relayed), the control token that every change needs, and the gate that puts them together for one
request from one client address (token failures slow that address down, every refusal is counted by kind).

A refusal always says why, so that the page can show the operator what to change. Engaging the emergency stop
needs no token: any local viewer may stop the robot (it only stops); releasing it needs the token."""
from __future__ import annotations

import collections
import hmac
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from poulbot.tooling.refusals import RefusalCounter

MAX_REQUEST_BYTES = 8192
# The page's requests are flat objects (a parameter value is a scalar or a short list): 8 levels leave room and
# keep the parser's recursion far from Python's limit.
MAX_NESTING = 8
MAX_NUMBER_CHARS = 32  # a JavaScript number never needs more; Python would otherwise parse 4300-digit integers
MAX_FIELD_CHARS = {"token": 256, "name": 128, "text": 1000, "request_id": 64, "robot": 64}
MIN_TOKEN_CHARS = 8
# Requests that change the experiment: each needs the token.
CONTROL_OPS = ("set_parameter", "start", "pause", "resume", "stop", "release_emergency_stop")
# Requests anyone who can open the page may send: reading the parameters, and stopping the robot.
PUBLIC_OPS = ("get_parameters", "emergency_stop")
OPS = CONTROL_OPS + PUBLIC_OPS


class RequestError(ValueError):
    """A request the monitor refuses; the message is shown to the operator, `kind` names the refusal in the
    counts (e.g. "too deep", "wrong token")."""

    def __init__(self, message: str, kind: str = "bad request", request_id: int | str | None = None):
        super().__init__(message)
        self.kind = kind
        self.request_id = request_id  # when the request was parsed far enough to have one (for the reply)


@dataclass(frozen=True)
class Request:
    op: str
    request_id: int | str | None = None
    token: str = ""
    name: str = ""  # set_parameter
    value: Any = None  # set_parameter
    text: str = ""  # start: operator note; stop: reason
    robot: str = ""  # whose behaviour node (several robots: one each); "" = the only one, or every one (e-stop)


def nesting_depth(text: str) -> int:
    """The deepest nesting of arrays and objects in JSON text (brackets inside strings do not count), found
    without parsing, so that a deep document is refused before the recursive parser sees it."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _json_number(text: str, convert):
    if len(text) > MAX_NUMBER_CHARS:
        raise RequestError(f"number of {len(text)} characters refused: at most {MAX_NUMBER_CHARS}", "bad number")
    value = convert(text)
    if isinstance(value, float) and not math.isfinite(value):
        raise RequestError(f"number {text[:40]} is out of range (not a finite double)", "bad number")
    return value


def _no_constant(name: str):
    raise RequestError(f"{name} is not a number the monitor takes (JSON has no NaN or Infinity)", "bad number")


def _check_text(value: Any) -> None:
    """Every string (keys too) must be text that UTF-8 can carry: JSON escapes such as "\\ud800" decode to a
    lone surrogate, which no later step could encode."""
    if isinstance(value, str):
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            raise RequestError("request has a string with a lone surrogate (e.g. \\ud800): not text", "bad text") \
                from None
    elif isinstance(value, dict):
        for key, item in value.items():
            _check_text(key)
            _check_text(item)
    elif isinstance(value, list):
        for item in value:
            _check_text(item)


def parse_request(raw: str | bytes) -> Request:
    """One JSON object from the page: {"op": ..., "request_id": ..., "token": ..., ...}. Anything else raises
    RequestError (never another exception)."""
    if len(raw) > MAX_REQUEST_BYTES:
        raise RequestError(f"request of {len(raw)} bytes refused: at most {MAX_REQUEST_BYTES}", "too large")
    if isinstance(raw, (bytes, bytearray, memoryview)):
        try:
            raw = bytes(raw).decode("utf-8")
        except UnicodeDecodeError as error:
            raise RequestError(f"request is not UTF-8 text: {error.reason} at byte {error.start}", "bad text") \
                from None
    elif not isinstance(raw, str):
        raise RequestError(f"request must be text, not {type(raw).__name__}", "bad request")
    size = len(raw.encode("utf-8", "surrogatepass"))
    if size > MAX_REQUEST_BYTES:
        raise RequestError(f"request of {size} bytes refused: at most {MAX_REQUEST_BYTES}", "too large")
    depth = nesting_depth(raw)
    if depth > MAX_NESTING:
        raise RequestError(f"request nested {depth} levels deep refused: at most {MAX_NESTING}", "too deep")
    try:
        message = json.loads(raw, parse_int=lambda t: _json_number(t, int),
                             parse_float=lambda t: _json_number(t, float), parse_constant=_no_constant)
    except RequestError:
        raise
    except RecursionError:  # the depth check should have caught it: refused all the same
        raise RequestError(f"request nested too deep: at most {MAX_NESTING} levels", "too deep") from None
    except ValueError as error:
        raise RequestError(f"request is not JSON: {error}", "not json") from None
    _check_text(message)
    if not isinstance(message, dict):
        raise RequestError("request must be a JSON object with an 'op' field", "not an object")
    op = message.get("op")
    if op not in OPS:
        raise RequestError(f"unknown op {_short(op)}: one of {', '.join(OPS)}", "unknown op")
    request_id = message.get("request_id")
    if request_id is not None and (isinstance(request_id, bool) or not isinstance(request_id, (int, str))):
        raise RequestError("request_id must be a number or a string", "bad field")
    token, name, text = message.get("token", ""), message.get("name", ""), message.get("text", "")
    robot = message.get("robot", "")
    for key, value in (("token", token), ("name", name), ("text", text), ("robot", robot),
                       ("request_id", request_id)):
        if key != "request_id" and not isinstance(value, str):
            raise RequestError(f"'{key}' must be a string", "bad field")
        if isinstance(value, str) and len(value) > MAX_FIELD_CHARS[key]:
            raise RequestError(f"'{key}' of {len(value)} characters refused: at most {MAX_FIELD_CHARS[key]}",
                               "bad field")
    if op == "set_parameter" and (not name or "value" not in message):
        raise RequestError("set_parameter needs 'name' and 'value'", "bad field")
    if op == "emergency_stop":
        engaged = message.get("engaged", True)
        if not isinstance(engaged, bool):
            raise RequestError("'engaged' must be true (stop) or false (release, with the token)", "bad field")
        if not engaged:
            op = "release_emergency_stop"
    return Request(op, request_id, token, name, message.get("value"), text, robot)


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def reply(request_id, ok: bool, message: str, **extra) -> str:
    return json.dumps({"type": "reply", "request_id": request_id, "ok": bool(ok), "message": message, **extra},
                      allow_nan=False)


# --- the control token -----------------------------------------------------------------------------------------
class ControlToken:
    """The secret that every change needs, read from a file that only the experimenters can read. Without a
    token file the monitor is view-only and says so."""

    def __init__(self, secret: str | None, source: str = ""):
        self._secret = secret
        self.source = source

    @classmethod
    def from_file(cls, path: str | Path | None) -> "ControlToken":
        if not path:
            return cls(None)
        path = Path(path)
        try:
            secret = path.read_text().strip()
        except OSError as error:
            raise FileNotFoundError(f"token file {path}: {error.strerror}: create it (one line, at least "
                                    f"{MIN_TOKEN_CHARS} characters) or leave token_file empty for a view-only "
                                    f"monitor") from None
        if len(secret) < MIN_TOKEN_CHARS:
            raise ValueError(f"token file {path}: the token must be at least {MIN_TOKEN_CHARS} characters "
                             f"(found {len(secret)})")
        return cls(secret, str(path))

    @property
    def enabled(self) -> bool:
        return self._secret is not None

    def refusal(self, presented: str) -> str | None:
        """None if `presented` is the token, else why the request is refused."""
        if self._secret is None:
            return "control is disabled: this monitor was started without a token file (view only)"
        if not presented:
            return "refused: this needs the control token (enter it in the token field)"
        # surrogatepass: a token that is not valid text is simply wrong (parse_request refuses it before).
        if not hmac.compare_digest(presented.encode("utf-8", "surrogatepass"), self._secret.encode()):
            return "refused: wrong control token"
        return None


class TokenBackoff:
    """Growing delays for wrong tokens, per client address: after n wrong tokens in a row from one address, a
    request from it that needs the token is refused unchecked until first_delay_s * 2**(n-1) (at most
    max_delay_s) has passed, so that guessing costs time (2,000 guesses: hours, not seconds). The right token
    clears the address. At most max_addresses are remembered (the quietest forgotten first)."""

    def __init__(self, first_delay_s: float = 0.5, max_delay_s: float = 30.0, max_addresses: int = 4096):
        if not 0 < first_delay_s <= max_delay_s:
            raise ValueError(f"need 0 < first_delay_s <= max_delay_s, got {first_delay_s}, {max_delay_s}")
        self.first_delay_s, self.max_delay_s, self.max_addresses = first_delay_s, max_delay_s, max_addresses
        self._failures: collections.OrderedDict[str, tuple[int, float]] = collections.OrderedDict()

    def wait_s(self, address: str, now_s: float) -> float:
        """How long `address` must still wait before its next token is checked (0: now)."""
        entry = self._failures.get(address)
        return 0.0 if entry is None else max(0.0, entry[1] - now_s)

    def failed(self, address: str, now_s: float) -> float:
        """One more wrong token from `address`: the delay it now has to wait."""
        count = self._failures.pop(address, (0, 0.0))[0] + 1
        delay_s = min(self.first_delay_s * 2.0 ** min(count - 1, 60), self.max_delay_s)
        self._failures[address] = (count, now_s + delay_s)
        while len(self._failures) > self.max_addresses:
            self._failures.popitem(last=False)
        return delay_s

    def succeeded(self, address: str) -> None:
        self._failures.pop(address, None)

    def failures(self, address: str) -> int:
        return self._failures.get(address, (0, 0.0))[0]


class RequestGate:
    """One page request from one client address, parsed and authorised: `admit` returns the Request, or raises
    RequestError (nothing else, whatever the text) after counting the refusal by kind in `refusals`. Requests
    in CONTROL_OPS need the token; those in PUBLIC_OPS (reading the parameters, engaging the emergency stop)
    do not. `refuse` counts a refusal found later (e.g. a value out of range)."""

    def __init__(self, token: ControlToken, backoff: TokenBackoff | None = None,
                 refusals: RefusalCounter | None = None):
        self.token = token
        self.backoff = backoff or TokenBackoff()
        self.refusals = refusals or RefusalCounter()

    def admit(self, text: str | bytes, address: str, now_s: float) -> Request:
        try:
            request = parse_request(text)
            if request.op in CONTROL_OPS:
                try:
                    self._authorise(request, address, now_s)
                except RequestError as error:
                    error.request_id = request.request_id
                    raise
            return request
        except RequestError as error:
            self.refuse(error)
            raise
        except Exception as error:  # noqa: BLE001 - a bug here must refuse one request, not stop the monitor
            refusal = RequestError(f"request refused: internal error {type(error).__name__}: {error}",
                                   f"internal error: {type(error).__name__}")
            self.refuse(refusal)
            raise refusal from error

    def _authorise(self, request: Request, address: str, now_s: float) -> None:
        if not self.token.enabled:
            raise RequestError(f"{request.op}: {self.token.refusal(request.token)}", "view only")
        if not request.token:
            raise RequestError(f"{request.op}: {self.token.refusal('')}", "no token")
        wait_s = self.backoff.wait_s(address, now_s)
        if wait_s > 0:
            raise RequestError(f"{request.op}: refused unchecked: {self.backoff.failures(address)} wrong tokens "
                               f"from {address}; try again in {wait_s:.1f} s", "token rate limited")
        refusal = self.token.refusal(request.token)
        if refusal:
            delay_s = self.backoff.failed(address, now_s)
            raise RequestError(f"{request.op}: {refusal} (the next try from {address} is checked in "
                               f"{delay_s:g} s at the earliest)", "wrong token")
        self.backoff.succeeded(address)

    def refuse(self, error: RequestError) -> bool:
        """Count one refusal; True when it should be logged (the first of its kind, then one in 100)."""
        return self.refusals.count(error.kind)


# --- the parameter panel ---------------------------------------------------------------------------------------
TYPES = ("bool", "integer", "double", "string")


@dataclass
class ParameterInfo:
    """One parameter of the behaviour node, as its descriptor declares it."""

    name: str
    type: str  # one of TYPES (array parameters are shown, not edited)
    value: Any
    description: str = ""
    read_only: bool = False
    range: tuple[float, float] | None = None  # inclusive
    step: float = 0.0
    constraints: str = ""

    def as_json(self) -> dict:
        value = self.value
        if isinstance(value, float) and not math.isfinite(value):
            value = None
        return {"name": self.name, "type": self.type, "value": value, "description": self.description,
                "read_only": self.read_only, "range": list(self.range) if self.range else None, "step": self.step,
                "constraints": self.constraints}


@dataclass
class ParameterPanel:
    """The behaviour node's parameters as the page shows them, and the first check of a new value (type,
    read-only, range): what passes is relayed to the node, whose own answer (e.g. a cross-parameter rule) is
    final."""

    node_name: str
    parameters: dict[str, ParameterInfo] = field(default_factory=dict)

    @classmethod
    def of(cls, node_name: str, infos: Sequence[ParameterInfo], robot: str = "") -> "ParameterPanel":
        return cls(node_name, {info.name: info for info in sorted(infos, key=lambda i: i.name)}, robot)

    robot: str = ""  # the robot whose behaviour node this is, when the monitor shows one panel per robot

    def as_json(self) -> dict:
        return {"type": "parameters", "node": self.node_name, "robot": self.robot,
                "parameters": [info.as_json() for info in self.parameters.values()]}

    def encode(self) -> str:
        return json.dumps(self.as_json(), allow_nan=False)

    def set_value(self, name: str, value: Any) -> None:
        if name in self.parameters:
            self.parameters[name].value = value

    def check(self, name: str, value: Any) -> Any:
        """The value to send (converted to the parameter's type), or RequestError saying why not."""
        info = self.parameters.get(name)
        if info is None:
            known = ", ".join(self.parameters) or "none known yet"
            raise RequestError(f"{self.node_name} has no parameter '{name}' (parameters: {known})", "bad value")
        if info.read_only:
            raise RequestError(f"'{name}' is read-only: it is fixed when {self.node_name} starts (set it in its "
                               f"params file)", "bad value")
        converted = _convert(info, value)
        if info.range is not None:
            low, high = info.range
            if not low <= converted <= high:
                raise RequestError(f"{name} = {converted} is outside its range {_number(low)} .. {_number(high)}",
                                   "bad value")
            if info.step and info.type == "integer" and (converted - low) % info.step:
                raise RequestError(f"{name} = {converted} is not on its step {_number(info.step)} from "
                                   f"{_number(low)}", "bad value")
        return converted


def _number(value: float) -> str:
    return f"{value:g}"


def _convert(info: ParameterInfo, value: Any) -> Any:
    wanted = {"bool": "true or false", "integer": "an integer", "double": "a number", "string": "a string"}
    if info.type not in wanted:
        raise RequestError(f"'{info.name}' is a {info.type} parameter: the panel edits only "
                           f"{', '.join(TYPES)} parameters", "bad value")
    problem = RequestError(f"{info.name} must be {wanted[info.type]}, got {value!r}", "bad value")
    if info.type == "bool":
        if not isinstance(value, bool):
            raise problem
        return value
    if info.type == "string":
        if not isinstance(value, str):
            raise problem
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise problem
    if info.type == "integer":
        if float(value) != int(value):
            raise problem
        return int(value)
    return float(value)
