"""Run the processes of a launch file under the :class:`~oal_bringup.supervisor.Supervisor`.

`oal launch` and the demo go through here: every node of the file becomes a supervised
process (own session, log file), started in file order. A node marked ``on_exit="shutdown"``
(every node of the project's files) that exits stops the rest, as ``ros2 launch`` does (a trial
must not go on without one of its nodes); one without it exits alone and the others go on, as
there too. SIGINT/SIGTERM stop them all, last first.
"""

from __future__ import annotations

import os
import shlex
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from oal_bringup import rosenv
from oal_bringup.launch_xml import LaunchError, NodeLaunch, PackageIndex
from oal_bringup.supervisor import ProcessDied, ProcessSpec, Supervisor, SupervisorError


@dataclass(frozen=True)
class Readiness:
    """How to tell that one node is up (the demo waits for each before starting the next)."""

    pattern: str | None = None
    path: str | Path | None = None
    timeout_s: float = 20.0


def process_name(node: NodeLaunch) -> str:
    """The supervisor's name (and log file name) of a node: its namespaced name, '/' as '.'."""
    return node.name.replace("/", ".")


def launch_env() -> dict[str, str]:
    """The environment `source install/setup.bash` gives when this is a workspace checkout, else ours."""
    try:
        return rosenv.workspace_env()
    except rosenv.WorkspaceError:
        return dict(os.environ)


def resolve_file(positional: Sequence[str], env: Mapping[str, str]) -> tuple[Path, list[str]]:
    """(launch file, name:=value arguments) from `FILE args...` or `PKG FILE args...`."""
    if not positional:
        raise LaunchError("give a launch file (or a package and a launch file)")
    first, rest = positional[0], list(positional[1:])
    if Path(first).is_file():
        return Path(first), rest
    if rest and ":=" not in rest[0] and "/" not in first:
        path = PackageIndex.from_env(env).share(first) / "launch" / rest[0]
        if not path.is_file():
            raise LaunchError(f"package {first!r} has no launch file {rest[0]!r} ({path})")
        return path, rest[1:]
    raise LaunchError(f"launch file {first} does not exist")


def specs(nodes: Sequence[NodeLaunch], env: Mapping[str, str],
          ready: Mapping[str, Readiness] | None = None) -> list[ProcessSpec]:
    """Supervisor specs of a launch file's nodes (stopped with SIGINT, as ros2 launch does)."""
    ready = ready or {}
    out = []
    for node in nodes:
        r = ready.get(node.name, Readiness())
        out.append(ProcessSpec(process_name(node), list(node.cmd), env=dict(env), ready_pattern=r.pattern,
                               ready_path=r.path, ready_timeout_s=r.timeout_s))
    return out


class _Echo:
    """Copies new lines of the screen nodes' logs to the terminal, each prefixed with its node."""

    def __init__(self, sup: Supervisor, nodes: Sequence[NodeLaunch], out: Callable[[str], None]) -> None:
        self._sup = sup
        self._names = [process_name(n) for n in nodes if n.output in ("screen", "both")]
        self._offsets = dict.fromkeys(self._names, 0)
        self._out = out

    def poll(self) -> None:
        for name in self._names:
            try:
                managed = self._sup.get(name)
            except KeyError:
                continue  # not started yet
            try:
                with open(managed.log_path, "rb") as fh:
                    fh.seek(self._offsets[name])
                    data = fh.read()
            except OSError:
                continue
            complete = data[: data.rfind(b"\n") + 1]
            self._offsets[name] += len(complete)
            for line in complete.decode(errors="replace").splitlines():
                self._out(f"[{name}] {line}")


def last_line(text: str) -> str:
    """The last non-empty line of a log (a node's own one-line error, as it exits)."""
    return next((ln.strip() for ln in reversed(text.splitlines()) if ln.strip()), "")


def run(nodes: Sequence[NodeLaunch], env: Mapping[str, str], log_dir: Path, stop: threading.Event,
        out: Callable[[str], None] = print) -> int:
    """Start every node, echo the screen ones, stop all on ``stop`` or when an on_exit="shutdown"
    node exits; exit code."""
    by_name = {process_name(n): n for n in nodes}
    exited: dict[str, int] = {}  # nodes without on_exit="shutdown" that ended (the others went on)
    with Supervisor(log_dir) as sup:
        echo = _Echo(sup, nodes, out)

        def said(exc: ProcessDied) -> str:
            # a log-only node's last line (its error) is shown here; a screen node's is already shown
            node = by_name.get(exc.name)
            line = last_line(exc.log_tail) if node is not None and node.output == "log" else ""
            return f": {line}" if line else ""

        try:
            for spec in specs(nodes, env):
                sup.start(spec)
                out(
                    f"[oal launch] started {spec.name} (pid {sup.get(spec.name).proc.pid}): "
                    f"{shlex.join(spec.cmd)}"
                )
            while not stop.wait(0.1):
                echo.poll()
                try:
                    sup.check(ignore=exited)
                except ProcessDied as exc:
                    node = by_name.get(exc.name)
                    if node is None or node.on_exit == "shutdown" or exc.name in exited:
                        raise
                    echo.poll()
                    exited[exc.name] = exc.returncode
                    out(f"[oal launch] {exc.name} exited with code {exc.returncode} (log {exc.log_path})"
                        f"{said(exc)}; the others go on (it has no on_exit=\"shutdown\")")
        except ProcessDied as exc:
            echo.poll()
            out(
                f"[oal launch] {exc.name} exited with code {exc.returncode} (log {exc.log_path}){said(exc)}; "
                "stopping the others"
            )
            codes = sup.stop_all()
            out(f"[oal launch] exit codes: {codes}")
            return 1 if exc.returncode != 0 else 0
        except SupervisorError as exc:
            out(f"[oal launch] {exc}")
            sup.stop_all()
            return 1
        out("[oal launch] stopping every node (SIGINT, last started first)")
        codes = sup.stop_all()
        echo.poll()
        out(f"[oal launch] exit codes: {codes}")
        bad = {k: v for k, v in {**codes, **exited}.items() if v not in (0, None)}
        return 1 if bad else 0
