"""Is a directory a bench bag a reader can open? The one-line reason a user can act on, if not.

``amb-analyze`` and ``amb-bag-repair`` ask before they read or write anything, so a typo, a file
that is no MCAP, a bag whose recorder was killed (no MCAP summary, no metadata.yaml) or a corrupt
metadata.yaml is refused with one line saying what to do, and nothing is created or copied.
"""
from __future__ import annotations

import fcntl
from pathlib import Path

import yaml
from mcap.opcode import Opcode

MAGIC = b"\x89MCAP0\r\n"
FOOTER_BYTES = 29                  # opcode u8, length u64, summary start u64, summary offset start u64, crc u32


def mcap_file(bag_dir: Path) -> Path:
    """The bag's ``<run>_0.mcap`` (or its only .mcap file); FileNotFoundError otherwise."""
    bag_dir = Path(bag_dir)
    p = bag_dir / f"{bag_dir.name}_0.mcap"
    if p.exists():
        return p
    files = sorted(bag_dir.glob("*.mcap"))
    if len(files) != 1:
        raise FileNotFoundError(f"{bag_dir}: expected one .mcap file, found {len(files)}")
    return files[0]


#: a file a live recorder holds locked (flock) in its bag directory; the kernel drops the lock when
#: the recorder's process ends however it ends, so a lock that can be taken is a killed recorder's
RECORDING_LOCK = ".recording"


def hold_recording_lock(bag_dir: Path):
    """Lock ``bag_dir``'s RECORDING_LOCK for this process (the open file; close it to release)."""
    f = open(Path(bag_dir) / RECORDING_LOCK, "w")
    fcntl.flock(f, fcntl.LOCK_EX)
    return f


def release_recording_lock(bag_dir: Path, lock) -> None:
    """Remove the lock file, then release it (a reader never sees a released lock of a live bag)."""
    try:
        (Path(bag_dir) / RECORDING_LOCK).unlink()
    except OSError:
        pass
    lock.close()


def being_recorded(bag_dir: Path) -> bool:
    """Whether a live recorder holds ``bag_dir``'s RECORDING_LOCK."""
    path = Path(bag_dir) / RECORDING_LOCK
    if not path.exists():
        return False
    try:
        with open(path, "r") as f:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:
        return False
    return False


def starts_as_mcap(path: Path) -> bool:
    with open(path, "rb") as f:
        return f.read(len(MAGIC)) == MAGIC


def mcap_is_complete(path: Path) -> bool:
    """The file ends with a footer record and the closing magic (a recorder that closed it)."""
    size = path.stat().st_size
    if size < 2 * len(MAGIC) + FOOTER_BYTES:
        return False
    with open(path, "rb") as f:
        f.seek(size - len(MAGIC))
        if f.read(len(MAGIC)) != MAGIC:
            return False
        f.seek(size - len(MAGIC) - FOOTER_BYTES)
        rec = f.read(FOOTER_BYTES)
    return rec[0] == Opcode.FOOTER


def repairable_reason(bag_dir) -> str | None:
    """Why ``amb-bag-repair`` cannot work on ``bag_dir`` (not a directory with one MCAP file), or None."""
    p = Path(bag_dir)
    if not p.exists():
        return f"{p} does not exist (a bag directory bags/<run> is expected)"
    if not p.is_dir():
        return f"{p} is not a directory (a bag directory bags/<run> is expected)"
    if being_recorded(p):
        return (f"{p} is being recorded (its recorder is running): wait until the recording ends "
                f"(/daq/recording says recording: false)")
    try:
        mcap = mcap_file(p)
    except FileNotFoundError as exc:
        return f"{exc}: not a bag directory"
    try:
        if not starts_as_mcap(mcap):
            return f"{mcap} is not an MCAP file (it does not start with the MCAP magic)"
    except OSError as exc:
        return f"{mcap} cannot be read: {exc.strerror or exc}"
    return None


def unreadable_reason(bag_dir) -> str | None:
    """Why a reader cannot open ``bag_dir`` as it is, with what to do about it, or None."""
    why = repairable_reason(bag_dir)
    if why:
        return why
    p = Path(bag_dir)
    repair = f"run `amb-bag-repair {p}` first"
    if not mcap_is_complete(mcap_file(p)):
        return f"{p}: its MCAP file has no summary (the recorder was killed before closing it): {repair}"
    meta = p / "metadata.yaml"
    if not meta.exists():
        return f"{p} has no metadata.yaml (the recorder was killed before writing it): {repair}"
    try:
        info = yaml.safe_load(meta.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        return f"{meta} cannot be read ({type(exc).__name__}): {repair} (it rewrites metadata.yaml)"
    if not isinstance(info, dict) or not isinstance(info.get("rosbag2_bagfile_information"), dict):
        return (f"{meta} is not a rosbag2 metadata file (no rosbag2_bagfile_information): {repair} "
                f"(it rewrites metadata.yaml)")
    return None
