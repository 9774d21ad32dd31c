"""hardware/PROTOCOL.md states exactly the message table the code uses, and its version."""
from __future__ import annotations

import re
from pathlib import Path

from hardware import protocol as P

DOC = Path(__file__).resolve().parents[2] / "hardware" / "PROTOCOL.md"


def test_every_message_format_is_documented_verbatim():
    text = DOC.read_text()
    for mid, fmt in P.MESSAGE_FORMATS:
        assert f"0x{mid:02X} {fmt}" in text, f"PROTOCOL.md lacks '0x{mid:02X} {fmt}'"
    documented = re.findall(r"^0x([0-9A-F]{2}) ", text, flags=re.M)
    assert sorted(int(x, 16) for x in documented) == sorted(m for m, _ in P.MESSAGE_FORMATS)


def test_version_and_constants_match():
    text = DOC.read_text()
    assert text.startswith(f"# PC ↔ Main board protocol — version {P.PROTOCOL_VERSION}")
    assert f"`count` = 1..{P.MAX_COUNT} steps" in text
    assert "Q12" in text and P.FRAC_BITS == 12
    for f in P.Fault:
        if f.value:
            assert f"| {f.name} | {f.value} |" in text
    for e in P.ErrorCode:
        assert f"{e.value} {e.name}" in text
