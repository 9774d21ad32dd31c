"""The two boards the board-level tests run on, behind one small interface.

``emulator``: the Python emulator (hardware/emulator.py, 10 MHz clock) on a pty;
``firmware``: the ATmega2560 firmware ELF in simavr (hardware/firmware_sim.py,
2 MHz clock) on a pty.  The host side is the real ``Board`` over pyserial in
both cases.  The oracle is what the board *did*, never what crossed the wire:
the emulator's step log, or the STEP/DIR/ENABLE pin edges the simulated chip
drove (read after ``stop()``: the harness flushes its log on exit).
"""
from __future__ import annotations

import time

import numpy as np
import pytest

from hardware import protocol as P
from hardware.axis import BoardConfig
from hardware.board import Board
from hardware.emulator import Emulator
from hardware.firmware_sim import CLOCK_START_STEP, DEBIAN_PACKAGES, FirmwareSim, missing_tools

BOARDS = ("emulator", "firmware")
SKIP_FIRMWARE = f"firmware board: needs the Debian packages {DEBIAN_PACKAGES}"


#: Known state of the firmware (hardware/firmware) against these tests: while set, the firmware
#: cases run as non-strict xfail (XPASS when they pass) - delete it once they pass.
FIRMWARE_KNOWN_ISSUE = ""


def skip_unless_available(kind: str, request=None) -> None:
    if kind == "firmware" and missing_tools():
        pytest.skip(SKIP_FIRMWARE)
    if kind == "firmware" and FIRMWARE_KNOWN_ISSUE and request is not None:
        request.applymarker(pytest.mark.xfail(reason=FIRMWARE_KNOWN_ISSUE, strict=False))


class BoardUnderTest:
    """One board (``kind`` in BOARDS), started at ``positions`` and, optionally, near the clock wrap."""

    def __init__(self, kind: str, *, error_rate: float = 0.0, positions=(0, 0, 0),
                 clock_before_wrap_s: float | None = None, seed: int = 1):
        self.kind = kind
        self.positions = tuple(int(v) for v in positions)
        self.error_rate = error_rate
        self.seed = seed
        self.clock_before_wrap_s = clock_before_wrap_s
        self.emu = self.sim = None
        self.hosts = []
        self.clock_hz = 10_000_000 if kind == "emulator" else 2_000_000
        self.clock_start = 0
        self.port = None

    def start(self) -> "BoardUnderTest":
        if self.clock_before_wrap_s is not None:
            ticks = int(self.clock_before_wrap_s * self.clock_hz)
            if self.kind == "firmware":          # the harness takes multiples of 2^16 ticks
                ticks = -(-ticks // CLOCK_START_STEP) * CLOCK_START_STEP
            self.clock_start = P.CLOCK_MOD - ticks
        if self.kind == "emulator":
            self.emu = Emulator(byte_error_rate=self.error_rate, seed=self.seed,
                                initial_positions=self.positions, initial_clock=self.clock_start).start()
            self.port = self.emu.port
        else:
            self.sim = FirmwareSim(error_rate=self.error_rate, seed=self.seed, clock_start=self.clock_start)
            self.port = self.sim.start()
            if any(self.positions):              # the chip boots at 0: declare the start (unconfigured board)
                b = Board(self.port, BoardConfig())
                b.open()
                try:
                    b.home(steps=self.positions)
                finally:
                    b.close()
        return self

    # ------------------------------------------------------------ hosts
    def host(self, config, robot=None, activate=True, **kw) -> Board:
        b = Board(self.port, config, robot=robot, **kw)
        b.open()
        self.hosts.append(b)
        if activate:
            b.configure()
            b.activate()
        return b

    # ------------------------------------------------------------ pins
    def set_estop_input(self, asserted: bool = True) -> None:
        if self.emu is not None:
            self.emu.set_estop_input(asserted)
        else:
            self.sim.set_estop_input(asserted)

    @property
    def alive(self) -> bool:
        if self.emu is not None:
            return self.emu._thread is not None and self.emu._thread.is_alive()
        return self.sim.alive

    def stop(self) -> None:
        """End the board (the firmware's edge log is complete afterwards)."""
        for b in self.hosts:
            b.close()
        self.hosts = []
        if self.emu is not None:
            self.emu._stop.set()
            if self.emu._thread is not None:
                self.emu._thread.join(2.0)
        elif self.sim is not None:
            self.sim.stop()

    def close(self) -> None:
        self.stop()
        if self.emu is not None:
            self.emu.stop()
        if self.sim is not None:
            self.sim.cleanup()

    # ------------------------------------------------------------ oracle (after stop)
    def steps(self, axis: int, dir_sign: int = 1) -> tuple:
        """(ticks, directions ±1) of every pulse of ``axis``; ticks = the board clock, unwrapped."""
        if self.emu is not None:
            t, d = self.emu.step_log(axis)
            return t.astype(np.int64), d.astype(np.int64)
        e = self._edges()
        neg = e.step_dirs[axis].astype(bool) ^ (dir_sign < 0)     # DIR high = negative (dir_sign +1)
        return e.step_ticks[axis] + self.clock_start, np.where(neg, -1, 1).astype(np.int64)

    def enable_edges(self, axis: int):
        """(tick, level) of the ENABLE pin (firmware), or None (the emulator has no pins)."""
        return None if self.emu is not None else self._edges().enable[axis]

    def estop_edges(self):
        return None if self.emu is not None else self._edges().estop

    def link_faults_injected(self) -> int:
        """Bytes corrupted on the wire in both directions."""
        if self.emu is not None:
            return self.emu.rx.corrupted + self.emu.tx.corrupted
        link = self.sim.stats()["link"]
        return link["to_board"]["corrupted"] + link["to_host"]["corrupted"]

    def _edges(self):
        if self._edge_cache is None:
            self._edge_cache = self.sim.edges()
        return self._edge_cache

    _edge_cache = None


def wait_board_tick(board: Board, tick: int, timeout_s: float = 10.0) -> None:
    """Sleep until the host's estimate of the board clock reaches ``tick`` (unwrapped)."""
    end = time.monotonic() + timeout_s
    while board.clock.board_tick(time.monotonic()) < tick:
        if time.monotonic() > end:
            raise TimeoutError(f"board clock did not reach {tick}")
        time.sleep(0.005)
