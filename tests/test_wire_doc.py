"""docs/transport.md's wire tables are the constants of agents/transport/wire.py (they cannot drift)."""

import re
import struct
from pathlib import Path

from agents.transport import wire

PAGE = Path(__file__).resolve().parents[1] / "docs" / "transport.md"
SIZES = {"s": 1, "B": 1, "H": 2, "Q": 8, "i": 4, "I": 4}
TYPES = {"B": "uint8", "H": "uint16", "Q": "uint64", "i": "int32", "I": "uint32"}


def _section(title):
    text = PAGE.read_text(encoding="utf-8")
    start = text.index(f"### {title}")
    end = text.find("\n### ", start + 1)
    return text[start:end if end > 0 else None]


def _rows(section):
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in section.splitlines() if re.match(r"\|\s*\d+\s*\|", line)]


def test_the_header_table_is_the_struct_layout():
    rows = _rows(_section("Header"))
    fields = re.findall(r"(\d*)([a-zA-Z])", wire.HEADER.format.lstrip("<"))
    assert wire.HEADER.format.startswith("<")  # little-endian, no padding
    offset, expect = 0, []
    for count, code in fields:
        width = int(count or 1) * SIZES[code]
        expect.append((offset, width, "bytes" if code == "s" else TYPES[code]))
        offset += width
    assert [(int(r[0]), int(r[1]), r[2]) for r in rows] == expect
    assert offset == wire.HEADER.size == 40
    names = [r[3] for r in rows]
    assert names == list(wire.Header._fields)
    assert "`SWRM`" in rows[0][4] and wire.MAGIC == b"SWRM" and f"| {wire.VERSION} |" in "| " + rows[1][4] + " |"
    assert "-1" not in str(rows) and "−1 the monitor, −2 the launcher" in rows[5][4]
    assert (wire.MONITOR, wire.LAUNCHER) == (-1, -2)


def test_the_table_of_kinds_is_every_kind():
    rows = _rows(_section("Kinds"))
    assert {int(r[0]): r[1] for r in rows} == {k: name.upper() for k, name in wire.KINDS.items()}
    assert [int(r[0]) for r in rows] == sorted(wire.KINDS)
    telemetry = next(r for r in rows if r[1] == "TELEMETRY")
    assert ", ".join(wire.DROP_REASONS) in telemetry[4] and f"({len(wire.DROP_REASONS)}," in telemetry[4]


def test_the_keys_table_is_the_keys_of_a_run():
    section = _section("Key expressions")
    keys = wire.Keys("RUN")
    for key in (keys.state(7), keys.telemetry(7), keys.range(7), keys.control, keys.progress, keys.estimate,
                keys.join, keys.alive(7), keys.monitor_alive):
        assert f"`{key.replace('RUN', '<run>').replace('/7/', '/<i>/').replace('/7', '/<i>')}`" in section, key
    assert keys.position((3, -1)) == "swarm/RUN/pos/3/-1" and keys.position((0, 2, -4)) == "swarm/RUN/pos/0/2/-4"
    assert "`swarm/<run>/pos/<cx>/<cy>[/<cz>]`" in section


def test_the_documented_run_hash_and_header_bytes():
    section = _section("Header")
    value = int(re.search(r"`demo` it is `(\d+)` \(`(0x[0-9a-f]+)`\)", section).group(1))
    hexed = int(re.search(r"\(`(0x[0-9a-f]+)`\)", section).group(1), 16)
    assert value == hexed == wire.run_hash("demo")
    printed = bytes.fromhex(re.search(r"```\n([0-9a-f ]+)\n```", section).group(1))
    built = wire.encode(wire.STATE, wire.run_hash("demo"), 3, 10, 2, 2, [1.0, 0.5, 0.5, 2.0])
    assert printed == built[:40]
    # the same bytes, by hand from the table: magic, version, kind, flags, hash, ids, length
    by_hand = (b"SWRM" + bytes([1, 1]) + (0).to_bytes(2, "little") + value.to_bytes(8, "little")
               + struct.pack("<iiiii", 3, 10, 2, 2, -1) + (32).to_bytes(4, "little"))
    assert printed == by_hand


def test_decode_is_public_with_header_and_blocks():
    run = wire.run_hash("any")
    rows = [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]]
    buf = struct.pack("<4sBBHQiiiiiI6d", b"SWRM", 1, wire.TELEMETRY, 0, run, 5, 40, 2, 3, -1, 48, *sum(rows, []))
    msg = wire.decode(buf)  # any run's
    assert msg.header == wire.Header(b"SWRM", 1, wire.TELEMETRY, 0, run, 5, 40, 2, 3, -1, 48)
    assert [b.tolist() for b in msg.blocks] == rows
    try:
        wire.decode(buf, wire.run_hash("other"))
    except wire.Dropped as exc:
        assert exc.reason == "foreign"
    else:
        raise AssertionError("another run's message was not dropped")
