"""The Main-board firmware (ATmega2560 ELF) on simavr: its generated message
table, its identity through the host's link layer, and STEP edges on the exact
ticks of hand-made segments (cycle-exact, from the harness's pin log)."""
from __future__ import annotations

import json
import shutil
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from hardware import protocol as P
from hardware.board import Board
from hardware.link import Link

FW = Path(__file__).resolve().parents[2] / "hardware" / "firmware"
BUILD = FW / "build"
PACKAGES = "gcc-avr avr-libc binutils-avr simavr libsimavr-dev libsimavrparts1"

pytestmark = pytest.mark.skipif(
    not (shutil.which("avr-gcc") and Path("/usr/include/simavr/sim_avr.h").exists() and shutil.which("cc")),
    reason=f"the firmware tests need the Debian packages {PACKAGES}")


@pytest.fixture(scope="module")
def built():
    r = subprocess.run(["make", "-s", "-C", str(FW), "all", "sim"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return BUILD / "firmware.elf", BUILD / "delta-sim"


class Sim:
    """The harness on the built ELF: port, and the edge log once stopped."""

    def __init__(self, built, tmp_path):
        elf, harness = built
        self.log = tmp_path / "edges.txt"
        self.proc = subprocess.Popen([str(harness), str(elf), "--log", str(self.log)],
                                     stdout=subprocess.PIPE, text=True)
        self.info = json.loads(self.proc.stdout.readline())
        self.port = self.info["port"]

    def stop(self) -> list:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            assert self.proc.wait(timeout=10) == 0
        return [line.split() for line in self.log.read_text().splitlines() if line and line[0] != "#"]


@pytest.fixture
def sim(built, tmp_path):
    s = Sim(built, tmp_path)
    yield s
    s.stop()


def _c_table(built, tmp_path) -> list:
    """The table as the firmware sees it: a host C program includes the generated header."""
    src = tmp_path / "dump.c"
    src.write_text(
        '#include <stdio.h>\n#include <string.h>\n#define MSGTABLE_DEFINE\n#define MSGTABLE_WITH_NAMES\n'
        '#include "msgtable.h"\n'
        'int main(void) {\n'
        '  printf("%lu %lu %lu %lu\\n", PROTOCOL_VERSION, FRAC_BITS, MAX_COUNT, N_AXES);\n'
        '  for (int i = 0; i < MSG_COUNT; i++) {\n'
        '    const struct msgdef *d = &MSGTABLE[i]; char names[512]; strcpy(names, MSGTABLE_NAMES[i].names);\n'
        '    printf("%d %s", d->id, MSGTABLE_NAMES[i].name);\n'
        '    char *tok = strtok(names, " ");\n'
        '    for (int k = 0; d->kinds[k]; k++, tok = strtok(0, " "))\n'
        '      printf(" %s%s=%%%c", k == d->group ? "*" : "", tok, d->kinds[k]);\n'
        '    printf("\\n");\n  }\n  return 0;\n}\n')
    exe = tmp_path / "dump"
    subprocess.run(["cc", "-I", str(BUILD), str(src), "-o", str(exe)], check=True)
    return subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()


def test_generated_table_equals_the_python_table(built, tmp_path):
    lines = _c_table(built, tmp_path)
    assert lines[0].split() == [str(P.PROTOCOL_VERSION), str(P.FRAC_BITS), str(P.MAX_COUNT), str(P.N_AXES)]
    want = [f"{mid} {' '.join(fmt.split())}" for mid, fmt in P.MESSAGE_FORMATS]
    assert lines[1:] == want


def test_the_start_margin_is_the_protocols(tmp_path):
    # LATE_SEGMENT's rule is the protocol's START_MARGIN_S on both boards (the emulator reads it
    # from hardware/protocol.py): the firmware's own constants, evaluated by a C compiler
    src = tmp_path / "margin.c"
    src.write_text('#include <stdio.h>\n#include "board.h"\n#include "config.h"\n'
                   'int main(void) { printf("%lu %lu\\n", (unsigned long)(START_MARGIN_TICKS), '
                   '(unsigned long)BOARD_CLOCK_HZ); return 0; }\n')
    exe = tmp_path / "margin"
    subprocess.run(["cc", "-I", str(FW / "src"), str(src), "-o", str(exe)], check=True)
    ticks, hz = map(int, subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split())
    assert ticks / hz == pytest.approx(P.START_MARGIN_S, rel=1e-12)


def test_identity_through_the_host_link_and_board(sim):
    link = Link(sim.port, 115200, lost_timeout_s=1.0)
    link.open()
    try:
        m = link.request("identify", timeout=2.0)
    finally:
        link.close()
    assert m.name == "identity"
    f = m.fields
    assert (f["version"], f["axes"], f["frac_bits"], f["clock_hz"]) == (P.PROTOCOL_VERSION, 3, 12, 2_000_000)
    assert f["window"] >= 4 and f["queue_capacity"] >= 16
    assert 0 < f["max_rate_axis"] <= f["max_rate_total"]
    assert f["firmware"].startswith("delta-hw-avr")
    from hardware.axis import BoardConfig
    with Board(sim.port, BoardConfig()) as board:          # the host's own checks accept it
        assert board.identity.clock_hz == 2_000_000


def _request(link, name, items=(), **fields):
    m = link.request(name, items, timeout=2.0, **fields)
    assert m.name in ("ack", "status", "identity"), (name, m)
    return m


def test_step_edges_land_on_the_segment_ticks(sim):
    """Three axes, constant and accelerating segments, a DIR change: every rising
    edge on the tick of the segment formula; pulses >= the configured width."""
    link = Link(sim.port, 115200, lost_timeout_s=1.0)
    link.open()
    try:
        _request(link, "identify")
        for k in range(3):
            _request(link, "configure_axis", axis=k, kind=0, steps_per_rev=5000, transmission_micro=10_000_000,
                     dir=-1 if k == 2 else 1, min_steps=-10**6, max_steps=10**6, max_rate_hz=20_000,
                     max_accel=100_000)
        _request(link, "enable", axes=7)
        anchor = (_request(link, "get_status").fields["clock"] + 400_000) % (1 << 32)   # 0.2 s ahead
        _request(link, "move_start", clock=anchor)
        items = [(P.head(0, False, False), 400, 200 * 4096 + 777, -40),     # accelerating
                 (P.head(1, False, False), 300, 150 * 4096 + 2048, 0),      # constant, fractional
                 (P.head(2, True, False), 200, 400 * 4096, 3),
                 (P.head(0, False, True), 100, 250 * 4096, 0),
                 (P.head(1, True, True), 50, 300 * 4096, 5),                # reversal
                 (P.head(2, False, True), 8, 90_000 * 4096, 0)]             # beyond one timer period
        _request(link, "queue_steps", items=items)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline:
            st = _request(link, "get_status").fields
            if not st["flags"] & P.Flag.MOVING:
                break
            time.sleep(0.05)
        assert st["fault"] == 0 and st["done1"] == 2 and st["done2"] == 2 and st["done3"] == 2
        assert (st["pos1"], st["pos2"], st["pos3"]) == (500, 250, -192)
    finally:
        link.close()
    events = sim.stop()
    starts = {int(e[1]): int(e[2]) for e in events if e[0] == "C"}
    want = {0: [], 1: [], 2: []}
    tail = {0: anchor, 1: anchor, 2: anchor}
    for h, count, interval, add in items:
        k, neg, _ = P.split_head(h)
        t = P.segment_ticks(tail[k], count, interval, add)
        want[k].append((t, neg))
        tail[k] = int(t[-1])
    for k in range(3):
        rises = [e for e in events if e[0] == "S" and e[1] == str(k) and e[2] == "1"]
        falls = [e for e in events if e[0] == "S" and e[1] == str(k) and e[2] == "0"]
        ticks = np.array([int(e[3]) for e in rises])
        expect = np.concatenate([t for t, _ in want[k]])
        np.testing.assert_array_equal(ticks, expect)
        # the output-compare edge is on the tick boundary: under one tick (8 cycles) of CPU jitter
        sub = np.array([int(e[4]) - starts[k] - 8 * int(e[3]) for e in rises])
        assert sub.min() >= 0 and sub.max() < 8
        width = np.array([int(f[3]) for f in falls]) - ticks
        assert width.min() >= 5                      # STEP_PULSE_TICKS default, 2.5 us
        # DIR: the level at each rise is the segment's direction (axis 2 runs with dir=-1)
        dirs = [(int(e[3]), int(e[2])) for e in events if e[0] == "D" and e[1] == str(k)]
        level = np.array([([lv for t, lv in dirs if t < tk] or [0])[-1] for tk in ticks])
        neg = np.concatenate([np.full(t.size, n) for t, n in want[k]])
        assert np.array_equal(level, neg ^ (k == 2))
        enables = [e for e in events if e[0] == "E" and e[1] == str(k)]
        assert [e[2] for e in enables] == ["1"]     # energised once, never dropped
