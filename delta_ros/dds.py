"""Keep DDS traffic on loopback: point Fast DDS at the packaged profile.

Fast DDS reads ``FASTRTPS_DEFAULT_PROFILES_FILE`` when the first participant
is created (at ``rclpy.init``), so ``ensure_loopback`` must run before that.
A profile that is not the packaged one is refused: this suite must never send
traffic to non-loopback addresses by accident.  A user who has configured DDS
deliberately (a real robot on a network) sets ``DELTA_ROS_ALLOW_ANY_DDS=1``;
the refusal then becomes a warning.
"""
from __future__ import annotations

import filecmp
import os
import warnings
from pathlib import Path
from typing import MutableMapping

from delta_core.errors import DeltaError

PROFILE_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
ALLOW_ENV = "DELTA_ROS_ALLOW_ANY_DDS"
# Implementations that read the Fast DDS profile (others ignore it).
FASTDDS_RMWS = ("rmw_fastrtps_cpp", "rmw_fastrtps_dynamic_cpp")


class DdsConfigError(DeltaError, RuntimeError):
    """The DDS configuration would not keep traffic on loopback."""


def profile_path() -> Path:
    """The packaged loopback-only Fast DDS profile (next to this module)."""
    return Path(__file__).resolve().with_name("fastdds_loopback.xml")


def _same_profile(path: str, ours: Path) -> bool:
    p = Path(path)
    try:
        return p.resolve() == ours or (p.is_file() and filecmp.cmp(p, ours, shallow=False))
    except OSError:
        return False


def ensure_loopback(environ: MutableMapping[str, str] | None = None) -> Path:
    """Set the Fast DDS profile to the packaged one if unset; refuse any other.

    Returns the profile in use.  Raises DdsConfigError when the variable
    points to another file or another RMW is selected, unless
    ``DELTA_ROS_ALLOW_ANY_DDS=1`` (then it warns and leaves the setting).
    """
    env = os.environ if environ is None else environ
    ours = profile_path()
    if not ours.is_file():
        raise DdsConfigError(f"the packaged DDS profile {ours} is missing (reinstall delta-robots)")
    allow = env.get(ALLOW_ENV, "") == "1"
    problems = []
    rmw = env.get("RMW_IMPLEMENTATION", "")
    if rmw and rmw not in FASTDDS_RMWS:
        problems.append(f"RMW_IMPLEMENTATION={rmw} ignores the loopback profile")
    current = env.get(PROFILE_ENV, "")
    if not current:
        env[PROFILE_ENV] = str(ours)
        current = str(ours)
    elif not _same_profile(current, ours):
        problems.append(f"{PROFILE_ENV}={current} is not the loopback profile {ours}")
    if problems:
        msg = "; ".join(problems)
        if not allow:
            raise DdsConfigError(f"{msg} (DDS must stay on loopback; set {ALLOW_ENV}=1 "
                                 "if you configured DDS on purpose)")
        warnings.warn(f"{msg}: traffic may leave this machine ({ALLOW_ENV}=1)", stacklevel=2)
    return Path(current)
