"""Small builder for /diagnostics (diagnostic_msgs/DiagnosticArray) without diagnostic_updater."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
DIAGNOSTICS_TOPIC = "/diagnostics"


def status(name: str, level, message: str, values: dict, hardware_id: str = "amb_bench") -> DiagnosticStatus:
    s = DiagnosticStatus(name=name, message=message, hardware_id=hardware_id)
    s.level = level
    s.values = [KeyValue(key=str(k), value=_fmt(v)) for k, v in values.items()]
    return s


def array(stamp, statuses) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = list(statuses)
    return msg


def publisher_clash(node, topics) -> tuple[dict, str]:
    """({topic: publishers on the graph}, '' or the ERROR message naming each topic written by
    more than one publisher).

    The loop topics have one writer each (the plant, the controller) and /clock has one (the
    plant); more means a second bench (or a stray controller) on the same ROS domain, whose
    samples and commands mix with this one's: the controllers see both sample streams.
    """
    counts = {t: node.count_publishers(t) for t in topics}
    many = [f"{n} publishers on {t}" for t, n in counts.items() if n > 1]
    if not many:
        return counts, ""
    return counts, ("; ".join(many) + ": another bench or controller on this ROS domain shares the loop "
                    "(stop it, or move one bench to another ROS_DOMAIN_ID; a node killed moments ago stays "
                    "on the graph until its DDS lease expires)")


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)
