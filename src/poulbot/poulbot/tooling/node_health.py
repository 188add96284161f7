"""What a node refused and which of its callbacks failed, logged once per kind and counted in `/diagnostics`.

    health = health_of(node)
    health.refuse("led pattern out of range", "blink_period_s 40.0 s is outside [0, 10] s")

`run_nodes` (node_runner) catches any exception a callback raises and reports it here as a refusal of kind
"callback error: <Type> in <callback>", with its traceback logged the first time, so that one bad message never
stops a node. The `/diagnostics` publisher (reliable) and its 1 s timer are created on the first refusal: a
healthy node adds nothing to the graph."""
from __future__ import annotations

import traceback

from poulbot.tooling.refusals import RefusalCounter

_ATTRIBUTE = "_poulbot_health"


class NodeHealth:
    def __init__(self, node, log_every: int = 100):
        self.node = node
        self.refusals = RefusalCounter(log_every=log_every)
        self._publisher = None

    def refuse(self, kind: str, detail: str = "") -> None:
        """Count one refused input of this kind, and log it when it is the first of its kind (or the n-th)."""
        if self.refusals.count(kind):
            n = self.refusals.counts[kind]
            self.node.get_logger().warning(f"refused ({kind}){': ' + detail if detail else ''}; {n} of this kind so "
                                           f"far, {self.refusals.total} in all (counted in /diagnostics)")
        self._ensure_diagnostics()

    def callback_failed(self, where: str, error: BaseException) -> None:
        kind = f"callback error: {type(error).__name__} in {where}"
        if self.refusals.count(kind):
            n = self.refusals.counts[kind]
            text = "".join(traceback.format_exception(type(error), error, error.__traceback__)).rstrip()
            self.node.get_logger().error(f"{kind}: {error}; the node goes on ({n} so far, counted in /diagnostics)"
                                         + (f"\n{text}" if n == 1 else ""))
        self._ensure_diagnostics()

    @property
    def counts(self) -> dict[str, int]:
        return dict(self.refusals.counts)

    def _ensure_diagnostics(self) -> None:
        if self._publisher is not None:
            return
        from diagnostic_msgs.msg import DiagnosticArray

        from poulbot.tooling.qos import state_qos

        self._publisher = self.node.create_publisher(DiagnosticArray, "/diagnostics", state_qos())
        self.node.create_timer(1.0, self.publish)

    def publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

        status = DiagnosticStatus(level=DiagnosticStatus.WARN, name=f"{self.node.get_fully_qualified_name()}: inputs",
                                  message=self.refusals.summary(),
                                  values=[KeyValue(key=kind, value=str(n)) for kind, n in self.refusals.counts.items()])
        diagnostics = DiagnosticArray(status=[status])
        diagnostics.header.stamp = self.node.get_clock().now().to_msg()
        if self._publisher is not None:  # the timer calling this starts with the publisher
            self._publisher.publish(diagnostics)


def health_of(node) -> NodeHealth:
    """The node's NodeHealth, created on first use."""
    health = getattr(node, _ATTRIBUTE, None)
    if health is None:
        health = NodeHealth(node)
        setattr(node, _ATTRIBUTE, health)
    return health
