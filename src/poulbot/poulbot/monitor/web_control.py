"""What the web monitor's page may ask, without ROS: the requests it sends (parsed and refused with a reason),
the parameter panel built from the behaviour node's parameter descriptors (ranges shown, values checked before
they are relayed), and the control token that every change needs.

A refusal always says why, so that the page can show the operator what to change."""
from __future__ import annotations

import hmac
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

MAX_REQUEST_BYTES = 8192
MIN_TOKEN_CHARS = 8
# Requests that change the experiment: each needs the token.
CONTROL_OPS = ("set_parameter", "start", "pause", "resume", "stop")
OPS = CONTROL_OPS + ("get_parameters",)


class RequestError(ValueError):
    """A request the monitor refuses; the message is shown to the operator."""


@dataclass(frozen=True)
class Request:
    op: str
    request_id: int | str | None = None
    token: str = ""
    name: str = ""  # set_parameter
    value: Any = None  # set_parameter
    text: str = ""  # start: operator note; stop: reason


def parse_request(raw: str | bytes) -> Request:
    """One JSON object from the page: {"op": ..., "request_id": ..., "token": ..., ...}."""
    if len(raw) > MAX_REQUEST_BYTES:
        raise RequestError(f"request of {len(raw)} bytes refused: at most {MAX_REQUEST_BYTES}")
    try:
        message = json.loads(raw)
    except (ValueError, UnicodeDecodeError) as error:
        raise RequestError(f"request is not JSON: {error}") from None
    if not isinstance(message, dict):
        raise RequestError("request must be a JSON object with an 'op' field")
    op = message.get("op")
    if op not in OPS:
        raise RequestError(f"unknown op {op!r}: one of {', '.join(OPS)}")
    request_id = message.get("request_id")
    if request_id is not None and not isinstance(request_id, (int, str)):
        raise RequestError("request_id must be a number or a string")
    token, name, text = message.get("token", ""), message.get("name", ""), message.get("text", "")
    for key, value in (("token", token), ("name", name), ("text", text)):
        if not isinstance(value, str):
            raise RequestError(f"'{key}' must be a string")
    if op == "set_parameter" and (not name or "value" not in message):
        raise RequestError("set_parameter needs 'name' and 'value'")
    return Request(op, request_id, token, name, message.get("value"), text)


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
        if not hmac.compare_digest(presented.encode(), self._secret.encode()):
            return "refused: wrong control token"
        return None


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
    def of(cls, node_name: str, infos: Sequence[ParameterInfo]) -> "ParameterPanel":
        return cls(node_name, {info.name: info for info in sorted(infos, key=lambda i: i.name)})

    def as_json(self) -> dict:
        return {"type": "parameters", "node": self.node_name,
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
            raise RequestError(f"{self.node_name} has no parameter '{name}' (parameters: {known})")
        if info.read_only:
            raise RequestError(f"'{name}' is read-only: it is fixed when {self.node_name} starts (set it in its "
                               f"params file)")
        converted = _convert(info, value)
        if info.range is not None:
            low, high = info.range
            if not low <= converted <= high:
                raise RequestError(f"{name} = {converted} is outside its range {_number(low)} .. {_number(high)}")
            if info.step and info.type == "integer" and (converted - low) % info.step:
                raise RequestError(f"{name} = {converted} is not on its step {_number(info.step)} from "
                                   f"{_number(low)}")
        return converted


def _number(value: float) -> str:
    return f"{value:g}"


def _convert(info: ParameterInfo, value: Any) -> Any:
    wanted = {"bool": "true or false", "integer": "an integer", "double": "a number", "string": "a string"}
    if info.type not in wanted:
        raise RequestError(f"'{info.name}' is a {info.type} parameter: the panel edits only "
                           f"{', '.join(TYPES)} parameters")
    problem = RequestError(f"{info.name} must be {wanted[info.type]}, got {value!r}")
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
