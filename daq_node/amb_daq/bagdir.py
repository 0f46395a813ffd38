"""Where daq_node writes its bags: a relative ``bag_dir`` is resolved against one documented base.

The base, first that applies:

1. the environment variable ``AMB_BAG_BASE`` (e.g. ``AMB_BAG_BASE=$PWD amb-bench up``);
2. the bench's source checkout, when amb_daq runs from one (the editable install of
   ``make setup``, a colcon ``--symlink-install`` build): the directory holding ``daq_node/`` and
   ``bags/``, so the default ``bag_dir: bags`` is the repository's ``bags/`` whatever the working
   directory of the process (a colcon run starts nodes in ``ros_ws/`` or a build directory);
3. the working directory of the process (an installed package without a checkout).

An absolute ``bag_dir`` is used as it is.
"""
from __future__ import annotations

import os
import re
from pathlib import Path

BAG_BASE_ENV = "AMB_BAG_BASE"


def source_checkout() -> Path | None:
    """The bench repository amb_daq was loaded from, or None (an installed copy)."""
    root = Path(__file__).resolve().parent.parent.parent
    if (root / "daq_node" / "package.xml").is_file() and (root / "bags").is_dir():
        return root
    return None


def bag_base(env=None) -> tuple[Path, str]:
    """(base directory, what it is) for relative bag directories."""
    env = os.environ if env is None else env
    if env.get(BAG_BASE_ENV):
        return Path(env[BAG_BASE_ENV]).expanduser(), f"${BAG_BASE_ENV}"
    root = source_checkout()
    if root is not None:
        return root, "the bench checkout"
    return Path.cwd(), "the working directory"


def resolve_bag_dir(bag_dir, env=None) -> Path:
    """``bag_dir`` as an absolute path (see the module docstring)."""
    p = Path(str(bag_dir)).expanduser()
    if p.is_absolute():
        return p
    base, _ = bag_base(env)
    return (base / p).absolute()


#: what a run_label may hold: it becomes part of a directory name under bag_dir
RUN_LABEL_CHARS = re.compile(r"[A-Za-z0-9._+-]*")


def check_run_label(label: str) -> str | None:
    """None if ``label`` may suffix a run name (``bags/<UTC>_<catcher>_<label>``), else the reason:
    a path separator or '..' would put the bag outside bag_dir."""
    if not isinstance(label, str) or not RUN_LABEL_CHARS.fullmatch(label) or ".." in label:
        return (f"parameter run_label = {label!r} is refused: accepted letters, digits and . _ + - "
                f"(no path separator, no '..': the label is part of the bag's directory name)")
    return None
