"""A small process supervisor: start the stack's nodes, watch them, stop them.

There is no `ros2 launch` on these machines, and a trial must fail loudly when
any node dies. Every process gets its own session (so a signal reaches its
children), its output goes to a log file, and a node that exits while the trial
runs raises :class:`ProcessDied` carrying the tail of its log.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import time
from collections.abc import Callable, Collection, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path


class SupervisorError(RuntimeError):
    """A supervised process could not be started or did not become ready."""


class ProcessDied(SupervisorError):
    """A supervised process exited while it was expected to run."""

    def __init__(self, name: str, returncode: int, log_tail: str, log_path: Path):
        self.name = name
        self.returncode = returncode
        self.log_tail = log_tail
        self.log_path = log_path
        super().__init__(f"{name} exited with code {returncode} (log {log_path}):\n{log_tail}")


@dataclass(frozen=True)
class ProcessSpec:
    """What to run and how to tell that it is up."""

    name: str
    cmd: Sequence[str]
    env: Mapping[str, str] | None = None
    cwd: str | Path | None = None
    ready_pattern: str | None = None  # a regex its log must show once it is ready
    ready_path: str | Path | None = None  # or a path that must exist (e.g. a pty link)
    ready_timeout_s: float = 20.0
    stop_signal: int = signal.SIGINT
    stop_timeout_s: float = 10.0
    expected_exit: bool = False  # True for a process that finishes by itself (exit 0 is fine)


@dataclass
class Managed:
    spec: ProcessSpec
    proc: subprocess.Popen[bytes]
    log_path: Path
    started: float = field(default_factory=time.monotonic)

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except OSError:
            return ""

    def tail(self, lines: int = 40) -> str:
        return "\n".join(self.log_text().splitlines()[-lines:])


class Supervisor:
    """Start processes in order, check them, stop them in reverse order."""

    def __init__(self, log_dir: str | Path):
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self._managed: list[Managed] = []

    # -- starting -------------------------------------------------------------
    def start(self, spec: ProcessSpec) -> Managed:
        if any(m.spec.name == spec.name for m in self._managed):
            raise SupervisorError(f"a process named {spec.name!r} is already supervised")
        log_path = self.log_dir / f"{spec.name}.log"
        log = open(log_path, "w")  # noqa: SIM115 - owned by the child process
        try:
            proc = subprocess.Popen(
                list(spec.cmd), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                env=dict(spec.env) if spec.env is not None else None, cwd=spec.cwd,
                start_new_session=True,
            )
        except OSError as exc:
            raise SupervisorError(f"cannot start {spec.name}: {exc}") from exc
        finally:
            log.close()
        managed = Managed(spec, proc, log_path)
        self._managed.append(managed)
        self._wait_ready(managed)
        return managed

    def _wait_ready(self, m: Managed) -> None:
        spec = m.spec
        if spec.ready_pattern is None and spec.ready_path is None:
            return
        pattern = re.compile(spec.ready_pattern) if spec.ready_pattern else None
        deadline = time.monotonic() + spec.ready_timeout_s
        while time.monotonic() < deadline:
            if m.proc.poll() is not None and not spec.expected_exit:
                raise ProcessDied(spec.name, m.proc.returncode, m.tail(), m.log_path)
            ok_pattern = pattern is None or bool(pattern.search(m.log_text()))
            ok_path = spec.ready_path is None or os.path.exists(spec.ready_path)
            if ok_pattern and ok_path:
                return
            time.sleep(0.05)
        raise SupervisorError(
            f"{spec.name} was not ready within {spec.ready_timeout_s:.0f}s (log {m.log_path}):\n{m.tail()}"
        )

    # -- watching -------------------------------------------------------------
    def check(self, ignore: Collection[str] = ()) -> None:
        """Raise ProcessDied if a process that should run has exited (or one that may exit failed);
        processes named in ``ignore`` are known to have ended."""
        for m in self._managed:
            if m.spec.name in ignore:
                continue
            rc = m.proc.poll()
            if rc is None:
                continue
            if m.spec.expected_exit and rc == 0:
                continue
            raise ProcessDied(m.spec.name, rc, m.tail(), m.log_path)

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float, what: str,
                 poll_s: float = 0.1) -> None:
        """Wait until predicate() holds, checking every process meanwhile."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.check()
            if predicate():
                return
            time.sleep(poll_s)
        self.check()
        if not predicate():
            raise SupervisorError(f"timed out after {timeout_s:.0f}s waiting for {what}")

    def wait_exit(self, name: str, timeout_s: float) -> int:
        """Wait for a process that finishes by itself, checking the others meanwhile."""
        m = self.get(name)
        self.wait_for(lambda: m.proc.poll() is not None, timeout_s, f"{name} to finish")
        rc = int(m.proc.returncode)
        if rc != 0:
            raise ProcessDied(name, rc, m.tail(), m.log_path)
        return rc

    def get(self, name: str) -> Managed:
        for m in self._managed:
            if m.spec.name == name:
                return m
        raise KeyError(f"no supervised process {name!r}")

    # -- stopping -------------------------------------------------------------
    def stop(self, name: str) -> int | None:
        """Stop one process: its stop signal, then SIGTERM, then SIGKILL. Returns its exit code."""
        m = self.get(name)
        if m.proc.poll() is None:
            for sig, wait in ((m.spec.stop_signal, m.spec.stop_timeout_s), (signal.SIGTERM, 5.0),
                              (signal.SIGKILL, 5.0)):
                try:
                    os.killpg(m.proc.pid, sig)
                except ProcessLookupError:
                    break
                try:
                    m.proc.wait(timeout=wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        return m.proc.returncode

    def stop_all(self) -> dict[str, int | None]:
        """Stop every process, last started first; returns their exit codes."""
        codes: dict[str, int | None] = {}
        for m in reversed(self._managed):
            codes[m.spec.name] = self.stop(m.spec.name)
        return codes

    def __enter__(self) -> Supervisor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop_all()
