"""Claim a ROS 2 domain id no other test run on this machine holds."""

from __future__ import annotations

import fcntl
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO

# Domain ids 1..100 are safe on Linux with Fast DDS's default port mapping.
_DOMAINS = range(1, 101)


@dataclass
class DomainClaim:
    domain_id: int
    lock: IO[str]  # kept open: the flock lasts as long as this process


def claim_ros_domain() -> DomainClaim:
    lock_dir = Path(tempfile.gettempdir()) / "oal-ros-domains"
    lock_dir.mkdir(exist_ok=True)
    start = os.getpid() % len(_DOMAINS)
    order = list(_DOMAINS)[start:] + list(_DOMAINS)[:start]
    for domain in order:
        fh = open(lock_dir / f"{domain}.lock", "w")  # noqa: SIM115 - held for the session
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        fh.write(str(os.getpid()))
        fh.flush()
        return DomainClaim(domain, fh)
    raise RuntimeError("every ROS domain id 1..100 is held by another test run on this machine")
