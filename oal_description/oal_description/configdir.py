"""Where the project's shared configuration (`config/`) lives.

One lookup used by every package, in order: an explicit ``OAL_CONFIG_DIR``; the ``config/``
of the source checkout this module sits in (``<repo>/oal_description/oal_description/``);
else the copy colcon installs into ``share/oal_description/config``, found through the
ament index (``AMENT_PREFIX_PATH``, set by ``source install/setup.bash``).

The workspace is built with ``colcon build --symlink-install`` (the Makefile does): the installed
nodes then run the source tree's modules and so read its ``config/`` directly, the same files as
the venv tools. A plain-copy install that can see the source tree it was built from (its
workspace's ``src/oal_description``) is compared with it once per process; a difference is
reported in one line naming the files and the rebuild (docs/architecture.md, "One config/").
"""

from __future__ import annotations

import logging
import os
from functools import cache
from pathlib import Path

from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

ENV_VAR = "OAL_CONFIG_DIR"
PACKAGE = "oal_description"
_MARKER = "robot.yaml"


class ConfigNotFoundError(FileNotFoundError):
    """No configuration directory holding robot.yaml could be found."""


def _installed_share() -> Path | None:
    try:
        return Path(get_package_share_directory(PACKAGE)) / "config"
    except (PackageNotFoundError, ValueError, OSError):  # not on AMENT_PREFIX_PATH, or it is unset
        return None


def _candidates() -> list[Path]:
    found = [Path(__file__).resolve().parents[2] / "config"]  # the source checkout
    share = _installed_share()
    if share is not None:
        found.append(share)
    # a colcon install without AMENT_PREFIX_PATH: <ws>/install/<pkg>/lib/python3.X/site-packages/<pkg>/
    found.append(Path(__file__).resolve().parents[4] / "share" / PACKAGE / "config")
    return found


def config_dir() -> Path:
    """Return the configuration directory (the one holding robot.yaml)."""
    env = os.environ.get(ENV_VAR)
    if env:
        if not (Path(env) / _MARKER).is_file():
            raise ConfigNotFoundError(f"{ENV_VAR}={env!r} has no {_MARKER}")
        return Path(env)
    tried = _candidates()
    for k, cand in enumerate(tried):
        if (cand / _MARKER).is_file():
            if k:  # an installed copy, not the source checkout
                _report_stale_copy(str(cand))
            return cand
    raise ConfigNotFoundError(
        f"no config directory with {_MARKER} (looked in {', '.join(map(str, tried))}); "
        f"set {ENV_VAR} to the project's config/"
    )


def config_path(*parts: str) -> Path:
    """Path of a file under the configuration directory (not checked for existence)."""
    return config_dir().joinpath(*parts)


def source_config_of(installed: Path) -> Path | None:
    """The source tree's config/ an installed copy was built from: ``<ws>/install/.../config`` ->
    ``<ws>/src/oal_description`` (a link to the package in the checkout) -> its ``../config``."""
    for up in Path(installed).absolute().parents:
        if up.name == "install":
            pkg = up.parent / "src" / PACKAGE
            if not (pkg / "package.xml").is_file():
                return None
            cfg = pkg.resolve().parent / "config"
            return cfg if (cfg / _MARKER).is_file() else None
    return None


def _yaml_files(root: Path) -> set[str]:
    """The files setup.py installs from config/ (YAML configuration and JSON data)."""
    return {p.relative_to(root).as_posix() for ext in ("*.yaml", "*.json") for p in root.rglob(ext)
            if p.is_file()}


def stale_copy(installed: Path) -> str | None:
    """One line when the installed config/ differs from its source tree's (None: equal or no source)."""
    source = source_config_of(installed)
    if source is None or source.resolve() == Path(installed).resolve():
        return None
    differ = []
    for rel in sorted(_yaml_files(source) | _yaml_files(Path(installed))):
        a, b = source / rel, Path(installed) / rel
        if not b.is_file():
            differ.append(f"{rel} (not installed)")
        elif not a.is_file():
            differ.append(f"{rel} (only installed)")
        elif a.read_bytes() != b.read_bytes():
            differ.append(rel)
    if not differ:
        return None
    ws = next(up.parent for up in Path(installed).absolute().parents if up.name == "install")
    shown = ", ".join(differ[:6]) + (f" and {len(differ) - 6} more" if len(differ) > 6 else "")
    return (f"the installed config {installed} differs from the source tree's {source} in {shown}; "
            f"this process reads the installed copy: rebuild the workspace (make ws, or cd {ws} && "
            f"colcon build --symlink-install: config/ is then linked and edits need no rebuild)")


@cache
def _report_stale_copy(installed: str) -> None:
    """Say it once per process (a WARNING line on stderr), for each installed copy in use."""
    line = stale_copy(Path(installed))
    if line:
        logging.getLogger("oal_description.configdir").warning(line)
