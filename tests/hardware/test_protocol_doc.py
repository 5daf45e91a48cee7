"""docs/arm_bridge_protocol.md's byte-level examples are what mgemu's codec packs, and as a
session they drive the fake arm (real UDP) the way the document says."""

from __future__ import annotations

import re
import socket
from pathlib import Path

import pytest

from app.hardware.arm_bridge import (
    BRAKED,
    COMMAND,
    KIND_BRAKE,
    KIND_BYE,
    KIND_HELLO,
    KIND_PING,
    KIND_RELEASE,
    KIND_STOP,
    KIND_VELOCITY,
    STATE,
    ArmStatePacket,
    pack_command,
    pack_state,
    parse_state,
)
from app.hardware.fake_arm import FakeArm
from tests._wait import BOUND_S

pytestmark = pytest.mark.realtime

DOC = Path(__file__).resolve().parents[2] / "docs" / "arm_bridge_protocol.md"
NONCE = 0x0123456789ABCDEF
QD = (0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -0.25)
Z7 = (0.0,) * 7
EXPECTED = {
    "hello": pack_command(KIND_HELLO, 1, NONCE),
    "release": pack_command(KIND_RELEASE, 2, NONCE),
    "velocity": pack_command(KIND_VELOCITY, 3, NONCE, QD),
    "stop": pack_command(KIND_STOP, 4, NONCE),
    "ping": pack_command(KIND_PING, 5, NONCE),
    "brake": pack_command(KIND_BRAKE, 6, NONCE),
    "bye": pack_command(KIND_BYE, 7, NONCE),
    "state": pack_state(
        ArmStatePacket(1234, NONCE, 3, 0, 12.5, (0.0, 0.5, 0.0, 1.0, 0.0, 1.5, 0.0), QD)
    ),
    "notice-refusal": pack_state(ArmStatePacket(0, NONCE, 0, BRAKED, 12.5, Z7, Z7)),
    "notice-bye": pack_state(ArmStatePacket(0, 0, 7, BRAKED, 12.5, Z7, Z7)),
}
SESSION = ("hello", "release", "velocity", "stop", "ping", "brake", "bye")


def doc_examples() -> dict[str, bytes]:
    """Every ``Example `name``` block of the document, as bytes.

    A block line is ``OFFSET  HEX BYTES  comment``; ``00 xN`` stands for N zero bytes. The
    offsets must follow the bytes exactly."""
    text = DOC.read_text()
    out: dict[str, bytes] = {}
    for m in re.finditer(r"^Example `([a-z-]+)`:.*?```text\n(.*?)```", text, re.M | re.S):
        name, block = m.group(1), m.group(2)
        data = bytearray()
        for line in block.strip().splitlines():
            off, hexpart, *_ = re.split(r"\s{2,}", line.strip())
            assert int(off, 16) == len(data), f"{name}: offset {off} after {len(data)} bytes"
            run = re.fullmatch(r"00 x(\d+)", hexpart)
            data += bytes(int(run.group(1))) if run else bytes.fromhex(hexpart)
        assert name not in out, f"example {name} appears twice"
        out[name] = bytes(data)
    return out


def test_every_example_is_in_the_doc_and_tested() -> None:
    """The document's examples are exactly the ones this test checks."""
    assert set(doc_examples()) == set(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_doc_hex_is_what_the_codec_packs(name: str) -> None:
    """Each example's hex equals the datagram mgemu packs from the example's fields."""
    got = doc_examples()[name]
    assert got == EXPECTED[name]
    assert len(got) == (STATE.size if name.startswith(("state", "notice")) else COMMAND.size)


def test_the_doc_session_drives_the_fake_arm() -> None:
    """Sent as they are, the examples' datagrams open a session on the fake arm, release
    it, move it, hold it, brake it and end it; the BYE is answered with the notice of the
    example (fields other than the arm's time and pose)."""
    arm = FakeArm(Z7, missed_cycles_to_brake=1000).start()  # no watchdog: a loaded host
    ex = doc_examples()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(BOUND_S)  # a bound on the next state, not a timing check
    addr = (arm.host, arm.command_port)

    def until_ack(seq: int) -> ArmStatePacket:
        while True:
            p = parse_state(sock.recv(2048))
            if p.ack_seq >= seq:
                return p

    try:
        seen = {}
        for seq, name in enumerate(SESSION, start=1):
            sock.sendto(ex[name], addr)
            seen[name] = until_ack(seq)
        assert seen["hello"].nonce == NONCE and seen["hello"].status == BRAKED
        assert seen["release"].status == 0
        assert seen["velocity"].status == 0 and seen["velocity"].qd_rad_s == QD
        assert seen["stop"].status == 0 and seen["stop"].qd_rad_s == Z7
        assert seen["brake"].status == BRAKED
        bye = seen["bye"]
        want = parse_state(ex["notice-bye"])
        assert (bye.seq, bye.nonce, bye.ack_seq, bye.status) == (
            want.seq, want.nonce, want.ack_seq, want.status,
        )  # fmt: skip
        assert arm.owner == 0
    finally:
        sock.close()
        arm.stop()
