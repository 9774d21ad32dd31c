"""The child processes of a run: the board emulator and nodes started as ``delta-ros node NAME``."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from .options import RunError


def _stop(proc: subprocess.Popen, timeout: float = 5.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class EmulatorProcess:
    """``delta-hw emulate --robot R --json [--firmware]`` as a child; its first line names the pty.

    ``firmware=True`` runs the real firmware ELF in simavr behind the same pty
    (the Python emulator otherwise).
    """

    def __init__(self, robot: str, firmware: bool = False):
        cmd = [sys.executable, "-m", "hardware.cli", "emulate", "--robot", robot, "--json"]
        if firmware:
            cmd.append("--firmware")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        line = self.proc.stdout.readline().decode()
        try:
            self.port = json.loads(line)["port"]
        except (ValueError, KeyError):
            err = self.proc.stderr.read().decode().strip().splitlines()[-1:] if self.proc.poll() is not None \
                else []
            self.stop()
            what = "firmware board emulator (simavr)" if firmware else "board emulator"
            raise RunError(f"the {what} did not start: {line.strip() or (err[0] if err else '?')}")

    def stop(self) -> None:
        _stop(self.proc)


class Children:
    """Nodes as child processes: ``delta-ros node NAME --ros-args --params-file F [remaps]``."""

    def __init__(self, params: dict, tmpdir: Path):
        self.params = params
        self.tmp = tmpdir
        self.procs = {}

    def start(self, name: str, ros_args=()) -> None:
        import yaml
        f = self.tmp / f"{name}.yaml"
        f.write_text(yaml.safe_dump({"/**": {"ros__parameters": self.params[name]}}))
        log = open(self.tmp / f"{name}.log", "wb")
        self.procs[name] = (subprocess.Popen(
            [sys.executable, "-m", "delta_ros.cli", "node", name, "--ros-args", "--params-file", str(f),
             *ros_args],
            stdout=log, stderr=subprocess.STDOUT, env=dict(os.environ)), log)

    def check(self) -> None:
        for name, (p, _) in self.procs.items():
            if p.poll() is not None:
                tail = (self.tmp / f"{name}.log").read_text(errors="replace").strip().splitlines()[-1:]
                raise RunError(f"node {name} exited with status {p.returncode}: "
                               f"{tail[0] if tail else 'no output'}")

    def problems(self, lines: int = 3) -> str:
        """The last warning/error lines each child logged ('' if none): what a timed-out wait
        reports, since the logs go with the run's temporary folder."""
        out = []
        for name, (_, log) in self.procs.items():
            log.flush()
            text = (self.tmp / f"{name}.log").read_text(errors="replace").splitlines()
            bad = [ln.strip() for ln in text if "[ERROR]" in ln or "[WARN]" in ln or "Error" in ln][-lines:]
            if bad:
                out.append(f"{name}: " + " | ".join(bad))
        return "; ".join(out)

    def stop(self) -> None:
        for p, _ in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        end = time.monotonic() + 5.0
        for p, log in self.procs.values():
            try:
                p.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            log.close()
        self.procs = {}
