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


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)
