"""`mgemu serve`: the engine process and the viser console, until Ctrl-C."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from app.config import Config
from app.cpu import keep_off_engine_cpu
from app.engine.process import EngineHandle
from app.recording.live import LiveSpec
from app.ui.console import run_console
from app.ui.roles import announce_token, resolve_token


def serve(cfg: Config, token: str | None, log_dir: Path, foxglove_port: int | None = None) -> int:
    """`mgemu serve`: engine process + viser console until Ctrl-C; with ``foxglove_port``
    the live session also streams to the Foxglove app (WebSocket, the console's host)."""
    choice = resolve_token(cfg.console.host, token, cfg.console.operator_token)
    live = None if foxglove_port is None else LiveSpec(cfg.console.host, foxglove_port)
    engine = EngineHandle(cfg, log_dir, live=live)
    engine.start()
    keep_off_engine_cpu()
    console = run_console(cfg, engine, cfg.console.host, cfg.console.port, choice.token)
    host = cfg.console.host
    url_host = f"[{host}]" if ":" in host else host  # an IPv6 address, e.g. ::
    print(f"mgemu console: http://{url_host}:{console.port}", flush=True)
    if live is not None:
        print(f"Foxglove live stream: ws://{url_host}:{live.port} (recorded sessions)", flush=True)
    token_file = announce_token(choice, sys.stdout)  # the token only on a terminal
    try:
        while engine.alive:
            time.sleep(0.5)
        print("error: the engine process stopped", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 0
    finally:
        if token_file is not None:
            token_file.unlink(missing_ok=True)
        console.stop()
        engine.close()
