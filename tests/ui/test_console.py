"""The console server on the real engine process over the kinematic rig (the cheap Rig
test double, see tests/test_rig_contract.py) with hand-crafted websocket clients."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path

import mujoco
import pytest

from app.config import load
from app.engine.messages import Command, Snapshot
from app.engine.process import EngineHandle
from app.ui import wire
from app.ui.console import ConsoleServer, run_console
from tests._wait import BOUND_S, wait_until
from tests.ui.raw_client import RawClient
from tests.ui.tiny_model import tiny_testbed_xml

pytestmark = pytest.mark.realtime

TOKEN = "test-token-123"
_SENTINELS = itertools.count()


class RecordingHandle(EngineHandle):
    """The real engine handle, keeping every command the console sent."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.sent: list[Command] = []

    def send(self, cmd: Command) -> int:
        self.sent.append(cmd)
        return super().send(cmd)

    def snap(self) -> Snapshot:
        """The newest snapshot (waits for the first one)."""
        wait_until(lambda: self.latest_snapshot() is not None)
        snap = self.latest_snapshot()
        assert snap is not None
        return snap


@pytest.fixture
def console(tmp_path: Path) -> Iterator[tuple[ConsoleServer, RecordingHandle]]:
    # explicit eq. (3): the engine refuses unstable m, K, C (test_refusals_reach_the_operator)
    cfg = load(
        "astro_landing",
        [
            "rig=kinematic",
            "controller.discretization=explicit",
            "controller.C=[1,1,1,1,1,1]",
            "console.operator_grace_s=0.5",
            "console.unlock_backoff_s=30",
        ],
    )
    eng = RecordingHandle(cfg, tmp_path)
    eng.start()
    eng.snap()
    model = mujoco.MjModel.from_xml_string(tiny_testbed_xml(cfg.robot.limbs.count))
    con = run_console(cfg, eng, "127.0.0.1", 0, token=TOKEN, model=model)
    yield con, eng
    con.stop()
    eng.close()


def connect(con: ConsoleServer) -> tuple[RawClient, int]:
    before = set(con.panels)
    client = RawClient(con.port)
    wait_until(lambda: set(con.panels) - before)
    return client, (set(con.panels) - before).pop()


def uuid(con: ConsoleServer, cid: int, widget: str) -> str:
    return con.panels[cid].widgets[widget]._impl.uuid


def claim(con: ConsoleServer, client: RawClient, cid: int, token: str) -> None:
    panel = con.panels[cid]
    client.set_value(panel.token._impl.uuid, token)
    wait_until(lambda: panel.token.value == token)
    client.set_value(panel.claim._impl.uuid, True)
    wait_until(lambda: any(w in panel.message.content for w in ("unlocked", "Wrong", "Too many")))


def handled(con: ConsoleServer, client: RawClient, cid: int) -> None:
    """Barrier (a sentinel, no sleep): every message ``client`` sent before has been
    handled and every operator action it could have queued has run.

    viser handles one connection's messages in order on its event loop (the console's
    callbacks do not await), so the sentinel typed into the client's own token field
    shows as that field's value only after the messages before it; the operator pool
    (one thread, first in first out) then runs a no-op after anything queued before.
    """
    panel = con.panels[cid]
    mark = f"sentinel-{next(_SENTINELS)}"
    client.set_value(panel.token._impl.uuid, mark)
    wait_until(lambda: panel.token.value == mark, what=f"client {cid}'s sentinel message")
    con.operator_pool.submit(lambda: None).result(timeout=BOUND_S)


def kinds(eng: RecordingHandle) -> list[str]:
    """The commands sent, without the console's log notices."""
    return [c.kind for c in eng.sent if c.kind != "log"]


def estop_uuid(con: ConsoleServer) -> str:
    return con.safety.estop._impl.uuid


def events(eng: RecordingHandle) -> list[str]:
    return [e["message"] for e in eng.snap().events]


def operator(con: ConsoleServer) -> tuple[RawClient, int]:
    op, oid = connect(con)
    claim(con, op, oid, TOKEN)
    wait_until(lambda: con.roles.is_operator(oid))
    return op, oid


def test_viewer_messages_change_nothing(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """A viewer's crafted messages to K and Start send no command to the engine, and the
    viewer's widget shows the engine's value again."""
    con, eng = console
    viewer, vid = connect(con)
    viewer.set_value(uuid(con, vid, "K_lin"), 500.0)
    viewer.set_value(uuid(con, vid, "start"), True)
    handled(con, viewer, vid)
    assert kinds(eng) == []
    wait_until(lambda: con.panels[vid].widgets["K_lin"].value == 0.0)
    viewer.close()


def test_viewer_estop_halts_and_the_operator_acknowledges(
    console: tuple[ConsoleServer, RecordingHandle],
) -> None:
    """A viewer's E-STOP faults a run and freezes sim time (who is logged); the viewer
    cannot acknowledge; the operator acknowledges, then resets to IDLE."""
    con, eng = console
    op, oid = operator(con)
    viewer, vid = connect(con)
    op.set_value(uuid(con, oid, "start"), True)
    wait_until(lambda: eng.snap().running and eng.snap().t_s > -0.5)
    viewer.set_value(estop_uuid(con), True)
    wait_until(lambda: eng.snap().safety_state == "FAULT")
    assert f"by client {vid} (viewer)" in eng.snap().safety_reason
    t = eng.snap().t_s
    wait_until(lambda: con.safety.ack.visible)
    viewer.set_value(con.safety.ack._impl.uuid, True)  # not the operator: refused
    op.set_value(uuid(con, oid, "reset"), True)  # not acknowledged yet: refused
    wait_until(lambda: "Acknowledge" in con.panels[oid].message.content)
    assert eng.snap().safety_state == "FAULT" and eng.snap().t_s == t
    op.set_value(con.safety.ack._impl.uuid, True)
    wait_until(lambda: eng.snap().safety_acknowledged)
    op.set_value(uuid(con, oid, "reset"), True)
    wait_until(lambda: eng.snap().safety_state == "IDLE")
    assert any(f"emergency stop by client {vid} (viewer)" in m for m in events(eng))
    assert any(m.startswith(f"ack_fault by client {oid} (operator)") for m in events(eng))
    op.close()
    viewer.close()


def test_operator_disconnect_pauses_after_the_grace(
    console: tuple[ConsoleServer, RecordingHandle],
) -> None:
    """When the operator's connection drops during a run, the run pauses (and holds)
    after console.operator_grace_s, and the log says why."""
    con, eng = console
    op, oid = operator(con)
    op.set_value(uuid(con, oid, "start"), True)
    wait_until(lambda: eng.snap().running)
    op.close()
    wait_until(lambda: eng.snap().safety_state == "PAUSED")
    assert "operator disconnected" in eng.snap().safety_reason
    assert any(f"operator client {oid} disconnected" in m for m in events(eng))


def test_takeover_is_announced_to_both(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """A second client with the token takes control: both panels say so, the log too."""
    con, eng = console
    op1, id1 = operator(con)
    op2, id2 = connect(con)
    claim(con, op2, id2, TOKEN)
    wait_until(lambda: con.roles.is_operator(id2))
    assert f"took over from client {id1}" in con.panels[id2].message.content
    wait_until(lambda: f"Client {id2} took control" in con.panels[id1].message.content)
    wait_until(lambda: any(f"took control from client {id1}" in m for m in events(eng)))
    op1.close()
    op2.close()


def test_unlock_tries_are_throttled_per_client(
    console: tuple[ConsoleServer, RecordingHandle],
) -> None:
    """After a wrong token the same client's next try is refused unseen (even the right
    token), while another client may still unlock."""
    con, _ = console
    guesser, gid = connect(con)
    claim(con, guesser, gid, "guess-1")
    assert "Wrong token" in con.panels[gid].message.content
    panel = con.panels[gid]
    guesser.set_value(panel.token._impl.uuid, TOKEN)
    wait_until(lambda: panel.token.value == TOKEN)
    guesser.set_value(panel.claim._impl.uuid, True)
    wait_until(lambda: "Too many wrong tokens" in panel.message.content)
    assert con.roles.operator_id is None
    other, oid = connect(con)
    claim(con, other, oid, TOKEN)
    wait_until(lambda: con.roles.is_operator(oid))
    guesser.close()
    other.close()


def test_foreign_origin_is_refused(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """A websocket from a page of another site is closed before it gets a panel; a page
    served by the console itself connects."""
    con, _ = console
    before = set(con.panels)
    evil = RawClient(con.port, origin="http://evil.example")
    assert evil.closed.wait(20.0), "a foreign Origin stayed connected"
    assert "http://evil.example" in con.refused_origins
    assert set(con.panels) == before
    good = RawClient(con.port, origin=f"http://127.0.0.1:{con.port}")
    wait_until(lambda: set(con.panels) - before)
    good.close()


def test_a_flooding_viewer_is_dropped_and_estop_still_wins(
    console: tuple[ConsoleServer, RecordingHandle],
) -> None:
    """A viewer sending thousands of messages has its excess dropped (on the wire, then by
    the widget rate limit: no command, no refresh per message), and the operator's E-STOP
    still faults the run."""
    con, eng = console
    op, oid = operator(con)
    op.set_value(uuid(con, oid, "start"), True)
    wait_until(lambda: eng.snap().running)
    viewer, vid = connect(con)
    k = uuid(con, vid, "K_lin")
    wire_dropped = wire.dropped_total
    for n in range(3000):
        viewer.set_value(k, float(100 + n % 2))
    op.set_value(estop_uuid(con), True)
    wait_until(lambda: eng.snap().safety_state == "FAULT")
    wait_until(lambda: (wire.dropped_total - wire_dropped) + con.gate.dropped.get(vid, 0) > 1000)
    assert kinds(eng) == ["start", "estop"]
    op.close()
    viewer.close()


def test_wrong_token_does_not_unlock(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """A wrong token leaves the client a viewer, with no operator at all."""
    con, _ = console
    client, cid = connect(con)
    claim(con, client, cid, "not-the-token")  # waits for the refusal
    handled(con, client, cid)
    assert con.roles.operator_id is None
    client.close()


def test_operator_sets_k_and_viewer_cannot(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """With the token the operator's K reaches the engine on all three axes; a second
    client hitting the operator's own widget id changes nothing."""
    con, eng = console
    op, oid = connect(con)
    viewer, vid = connect(con)
    claim(con, op, oid, TOKEN)
    wait_until(lambda: con.roles.is_operator(oid))
    op.set_value(uuid(con, oid, "K_lin"), 300.0)
    wait_until(lambda: "set_params" in kinds(eng))
    wait_until(lambda: eng.snap().params.K[:3] == (300.0, 300.0, 300.0))
    n = len(eng.sent)
    viewer.set_value(uuid(con, oid, "K_lin"), 900.0)  # someone else's widget id
    viewer.set_value(uuid(con, vid, "K_lin"), 900.0)
    handled(con, viewer, vid)
    assert len(eng.sent) == n and eng.snap().params.K[0] == 300.0
    op.close()
    viewer.close()


def test_operator_commands_and_estop(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """Start, then E-stop, each reach the engine as one command from the operator."""
    con, eng = console
    op, oid = connect(con)
    claim(con, op, oid, TOKEN)
    wait_until(lambda: con.roles.is_operator(oid))
    op.set_value(uuid(con, oid, "start"), True)
    wait_until(lambda: eng.snap().running)
    op.set_value(estop_uuid(con), True)
    wait_until(lambda: eng.snap().safety_state == "FAULT")
    assert "emergency stop" in eng.snap().safety_reason
    assert kinds(eng) == ["start", "estop"]
    op.close()


def test_refusals_reach_the_operator(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """A config-range refusal is caught in the console and a controller refusal comes
    back from the engine; both show their message and send nothing wrong."""
    con, eng = console
    op, oid = connect(con)
    claim(con, op, oid, TOKEN)
    wait_until(lambda: con.roles.is_operator(oid))
    panel = con.panels[oid]
    op.set_value(uuid(con, oid, "K_lin_axes"), [-1.0, 0.0, 0.0])
    wait_until(lambda: "must be >= 0" in panel.message.content)
    assert "set_params" not in kinds(eng)
    op.set_value(uuid(con, oid, "K_lin_axes"), [1e8, 0.0, 0.0])
    wait_until(lambda: "unstable" in panel.message.content)
    assert eng.snap().params.K[0] == 0.0
    op.close()


def test_disconnect_releases_control(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """When the operator's connection closes, nobody holds control."""
    con, _ = console
    op, oid = connect(con)
    claim(con, op, oid, TOKEN)
    wait_until(lambda: con.roles.is_operator(oid))
    op.close()
    wait_until(lambda: con.roles.operator_id is None)


def test_recording_and_download_list(console: tuple[ConsoleServer, RecordingHandle]) -> None:
    """Recording on makes a session log that every client's download list offers."""
    con, eng = console
    op, oid = connect(con)
    viewer, vid = connect(con)
    claim(con, op, oid, TOKEN)
    wait_until(lambda: con.roles.is_operator(oid))
    op.set_value(uuid(con, oid, "record"), True)
    wait_until(lambda: eng.snap().recording)
    wait_until(lambda: len(con.panels[vid].logs.options) == 1)
    (name,) = con.panels[vid].logs.options
    assert name.startswith("astro_landing-") and name.endswith(".mcap (recording)")
    path = con.log_path(name)
    # the recorder child writes the MCAP header shortly after the file appears
    assert path is not None
    wait_until(lambda: path.read_bytes().startswith(b"\x89MCAP"), what="the MCAP magic")
    op.close()
    viewer.close()
