"""Hostile and careless input files, made fresh in a folder: one builder per case.

``SECRET`` is written into the files that stand for "a file that is not a
robot file" (``--robot /etc/shadow``): no error may ever echo it.
"""
from __future__ import annotations

import os
from pathlib import Path

SECRET = "s3cr3t-Tok3n-7f9a"

# name -> (file name, bytes); FIFO / directory / device are added by make_all
_CONTENT = {
    "secret_lines": ("shadow", f"root:{SECRET}:19000:0:99999:7:::\ndaemon:*:{SECRET}\n".encode()),
    "secret_yaml": ("secret.yaml", f"password: {SECRET}\ntoken: [{SECRET}]\n".encode()),
    "secret_bad_yaml": ("secret2.yaml", f"key: '{SECRET}\n  - [{SECRET}: {{\n".encode()),
    "secret_toml": ("secret.toml", f"password = '{SECRET}'\n[x\n".encode()),
    "secret_value": ("secret3.yaml", f"preset: 3rus\nnotes: 7\nname: [{SECRET}, {SECRET}]\n".encode()),
    "alias_bomb": ("bomb.yaml", b"preset: 3rus\nnotes: &a [x, x, x, x, x, x, x, x, x]\n"
                   b"home: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\nI1: [*b, *b, *b, *b, *b, *b, *b, *b]\n"),
    "merge_key": ("merge.yaml", b"preset: 3rus\n<<: {R: 0.3}\n"),
    "duplicate_key": ("dup.yaml", b"preset: 3rus\nR: 0.27\nR: 0.4\n"),
    "duplicate_toml": ("dup.toml", b"preset = '3rus'\nR = 0.27\nR = 0.4\n"),
    "string_as_list": ("alpha.yaml", b"preset: 3rus\nalpha: \"024\"\n"),
    "bool_as_number": ("bool.yaml", b"preset: 3rus\ndrive: {steps_per_rev: true}\n"),
    "bool_as_length": ("bool2.yaml", b"preset: 3rus\nR: yes\n"),
    "bool_in_list": ("bool3.yaml", b"preset: 3rus\nhome: [0, false, -0.7]\n"),
    "string_number": ("str.yaml", b"preset: 3rus\nR: '0.27'\n"),
    "huge_integer": ("int.yaml", b"preset: 3rus\nR: " + b"9" * 400 + b"\n"),
    "huge_toml_integer": ("int.toml", b"preset = '3rus'\nm1 = 99999999999999999999\nR = 1e999\n"),
    "infinity": ("inf.yaml", b"preset: 3rus\nR: .inf\n"),
    "binary": ("bin.yaml", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256))),
    "latin1": ("latin.yaml", b"preset: 3rus\nnotes: caf\xe9\n"),
    "deep_nesting": ("deep.yaml", b"preset: 3rus\nhome: " + b"[" * 20000 + b"]" * 20000 + b"\n"),
    "deep_toml": ("deep.toml", b"home = " + b"[" * 20000 + b"]" * 20000 + b"\n"),
    "long_list": ("long.yaml", b"preset: 3rus\nhome: [" + b",".join([b"0.1"] * 200_000) + b"]\n"),
    "oversized": ("big.yaml", b"# " + b"x" * (3 << 20) + b"\n"),
    "not_a_mapping": ("list.yaml", b"- 1\n- 2\n"),
    "unknown_tag": ("tag.yaml", f"preset: !!python/object:os.system {SECRET}\n".encode()),
    "empty": ("empty.yaml", b""),
}

SPECIAL = ("fifo", "directory", "dev_zero", "missing", "nul_in_name")


def make_all(folder: Path) -> dict:
    """Every hostile file of this module in ``folder``: case name -> path."""
    out = {}
    for case, (name, data) in _CONTENT.items():
        p = folder / name
        p.write_bytes(data)
        out[case] = str(p)
    fifo = folder / "fifo.yaml"
    os.mkfifo(fifo)
    out["fifo"] = str(fifo)
    (folder / "adir.yaml").mkdir()
    out["directory"] = str(folder / "adir.yaml")
    out["dev_zero"] = "/dev/zero"
    out["missing"] = str(folder / "no-such-file.yaml")
    out["nul_in_name"] = "x\0y.yaml"
    (folder / "good.yaml").write_text("preset: 3rus\n")      # a good file, for "still accepts"
    out["good_robot"] = str(folder / "good.yaml")
    return out


def secret_free(text: str) -> bool:
    return SECRET not in text and "s3cr3t" not in text

CASES_ALL = tuple(sorted(set(_CONTENT) | set(SPECIAL)))
