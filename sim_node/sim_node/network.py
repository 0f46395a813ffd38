"""The bench's network rule and its installed files, for amb-bench and the launch file (no rclpy).

Closed by default (:func:`network_env`): discovery on the machine only
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and Fast DDS transports on loopback and shared memory
only (``config/fastdds_localhost.xml``). ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, or a peer in
ROS_STATIC_PEERS, opens it on purpose (docs/bench.md, "Network").
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from ament_index_python.packages import get_package_share_directory

#: the source tree's config/ (the files a plain venv install uses)
CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"


def _installed(name: str) -> Path:
    """config/<name>: the installed share/sim_node copy if ROS knows the package, else the source's."""
    try:
        p = Path(get_package_share_directory("sim_node")) / "config" / name
        if p.exists():
            return p
    except Exception:   # not in an ament prefix (plain venv): use the source tree
        pass
    return CONFIG_DIR / name


def default_params_file() -> Path:
    """config/bench.yaml: the installed share/sim_node copy if ROS knows the package, else the source."""
    return _installed("bench.yaml")


#: Fast DDS transports of the closed bench: loopback UDP and shared memory only (config/)
LOCALHOST_PROFILE = "fastdds_localhost.xml"
#: where Fast DDS looks for its XML profiles file (FASTRTPS_: Fast DDS 2.x = Jazzy; FASTDDS_: 3.x)
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
#: discovery ranges that keep the bench on the machine
_CLOSED_RANGES = ("LOCALHOST", "OFF")
_LOOPBACK_PEERS = ("localhost", "::1")


def localhost_profile_file() -> Path:
    """config/fastdds_localhost.xml: the installed share/sim_node copy if ROS knows the package, else the source."""
    return _installed(LOCALHOST_PROFILE)


def _static_peers(env) -> list[str]:
    return [p.strip() for p in env.get("ROS_STATIC_PEERS", "").split(";") if p.strip()]


def bench_is_open(env) -> bool:
    """Whether ``env`` opens the bench to other machines on purpose (docs/bench.md, "Network").

    Open: a discovery range other than LOCALHOST or OFF (SUBNET, SYSTEM_DEFAULT, and an empty
    value, which rcl reads as SUBNET), or a peer in ROS_STATIC_PEERS that is not this machine's
    loopback. An unset range counts as LOCALHOST (the bench's default).
    """
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST") not in _CLOSED_RANGES:
        return True
    return any(not (p.lower() in _LOOPBACK_PEERS or p.startswith("127.")) for p in _static_peers(env))


def network_env(env, profile=None) -> dict:
    """A copy of ``env`` with the bench's network settings (amb-bench, the launch file).

    * ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST (an explicit value is kept);
    * closed (the default, see :func:`bench_is_open`): PROFILE_VARS name ``profile`` (default
      :func:`localhost_profile_file`), so Fast DDS listens on loopback and shared memory only -
      LOCALHOST alone limits the bench's own discovery, not who may connect to it;
    * open: the bench's own profile is removed from PROFILE_VARS (the Makefile or an outer
      amb-bench may have set it), Fast DDS's default transports apply;
    * a profiles file of the user's own in either variable is never replaced or removed.
    """
    out = dict(env)
    out.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    profile = str(profile or localhost_profile_file())
    ours = {_resolved(p) for p in (profile, localhost_profile_file(),
                                   CONFIG_DIR / LOCALHOST_PROFILE)}
    if any(out.get(v) and _resolved(out[v]) not in ours for v in PROFILE_VARS):
        return out                                          # the user's own Fast DDS configuration
    opened = bench_is_open(out)
    for v in PROFILE_VARS:
        if not opened:
            out[v] = profile
        elif out.get(v):
            del out[v]
    return out


def network_summary(env) -> str:
    """One line for amb-bench's start-up message: how the bench meets the network."""
    rng = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    peers = ";".join(_static_peers(env))
    profile = next((env[v] for v in PROFILE_VARS if env.get(v)), None)
    where = f"discovery {rng or 'SUBNET'}" + (f", static peers {peers}" if peers else "")
    if bench_is_open(env):
        return f"network: OPEN to other machines ({where}" + (f"; Fast DDS profile {profile})" if profile else ")")
    if profile and Path(profile).name == LOCALHOST_PROFILE:
        return f"network: closed ({where}; loopback and shared memory only, {profile})"
    return f"network: {where}; transports from {profile or 'Fast DDS defaults'} (not the bench's loopback profile)"


def localhost_peer_slots() -> int:
    """maxInitialPeersRange of the bench's loopback profile: how many participant slots of the
    domain its announcements reach on 127.0.0.1."""
    ns = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(_installed(LOCALHOST_PROFILE)).getroot()
    return int(root.find(".//f:maxInitialPeersRange", ns).text)


def tool_shell_hint(env) -> str | None:
    """The line telling a user how a shell running ``ros2`` against a closed bench must be set up.

    The closed bench listens on loopback unicast only and announces itself to the ports of the
    first ``maxInitialPeersRange`` (32) participant slots of its domain; a shell without
    ROS_AUTOMATIC_DISCOVERY_RANGE (Jazzy's default SUBNET) announces itself by multicast only, so
    it is found only while it holds one of those 32 slots, and ``ros2 service call`` then waits
    "for service to become available" to its timeout. None for an open bench."""
    if bench_is_open(env):
        return None
    domain = env.get("ROS_DOMAIN_ID", "0") or "0"
    return (f"ros2 in another shell: export ROS_DOMAIN_ID={domain} ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST "
            f"(without the range a ros2 process finds this closed bench only among the domain's first "
            f"{localhost_peer_slots()} DDS participants)")


def _resolved(path) -> str:
    try:
        return str(Path(path).resolve())
    except (OSError, RuntimeError):
        return str(path)
