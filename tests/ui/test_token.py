"""The operator token: never in a session log, long enough off loopback, trimmed, shown
only on a terminal or in a file only its owner can read; the Docker image refuses without it."""

from __future__ import annotations

import io
import json
import re
import shutil
import stat
import subprocess
from pathlib import Path

import pytest
import yaml
from mcap.reader import make_reader

from app import config
from app.errors import ConfigError
from app.ui.roles import MIN_TOKEN_CHARS, TokenChoice, announce_token, is_loopback, resolve_token

SECRET = "Zq7-very-secret-operator-token"
REPO = Path(__file__).resolve().parents[2]


def test_to_yaml_redacts_the_token():
    """The config text that goes into logs and child processes has no token."""
    cfg = config.load(overrides=[f"console.operator_token={SECRET}"])
    assert cfg.console.operator_token == SECRET
    text = config.to_yaml(cfg)
    assert SECRET not in text
    assert config.validate(yaml.safe_load(text)).console.operator_token is None


def test_session_log_holds_no_token(tmp_path):
    """A session log (config metadata, attachment, messages) never contains the token:
    runner and engine both hand the recorder to_yaml(cfg)."""
    from app.recording.process_writer import ProcessRecorder

    cfg = config.load(values={"console.operator_token": SECRET})
    out = tmp_path / "run.mcap"
    with ProcessRecorder(out, config.to_yaml(cfg), compression="none") as rec:
        rec.write_params(0.0, {"K": list(cfg.controller.K)})
    assert SECRET.encode() not in out.read_bytes()
    with open(out, "rb") as f:
        reader = make_reader(f)
        metadata = [json.dumps(m.metadata) for m in reader.iter_metadata()]
        attachments = [a.data.decode("utf-8", "replace") for a in reader.iter_attachments()]
    assert any("operator_token" in t for t in metadata) and any(
        "operator_token" in t for t in attachments
    )  # the config is there, without the token


def test_short_token_refused_off_loopback():
    """A token under 16 characters is refused on 0.0.0.0, naming where it came from."""
    for given, env, cfg_tok, name in [
        ("short", {}, None, "--token"),
        (None, {"MGEMU_TOKEN": "short"}, None, r"\$MGEMU_TOKEN"),
        (None, {}, "short", "console.operator_token"),
    ]:
        with pytest.raises(ConfigError, match=f"{name}: .*at least {MIN_TOKEN_CHARS}"):
            resolve_token("0.0.0.0", given, cfg_tok, env)
    assert resolve_token("0.0.0.0", "x" * MIN_TOKEN_CHARS, None, {}).source == "argument"
    assert resolve_token("127.0.0.1", "short", None, {}).token == "short"


def test_token_whitespace_is_trimmed():
    """Tokens pasted with spaces or a newline can still be claimed."""
    assert resolve_token("127.0.0.1", "  tok  ", None, {}).token == "tok"
    assert resolve_token("127.0.0.1", None, None, {"MGEMU_TOKEN": "env-tok\n"}).token == "env-tok"
    assert resolve_token("127.0.0.1", "   ", None, {"MGEMU_TOKEN": " e "}).token == "e"
    cfg = config.load(values={"console.operator_token": "  spaced  "})
    assert cfg.console.operator_token == "spaced"
    assert config.load(values={"console.operator_token": "   "}).console.operator_token is None


def test_short_ipv4_loopback_forms():
    """127.1 is loopback (the resolver's short form); :: and 0.0.0.0 are not."""
    assert is_loopback("127.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("::") and not is_loopback("0.0.0.0") and not is_loopback("10.1")


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_random_token_printed_only_to_a_terminal():
    """On a terminal the random token is printed; the file is not written."""
    out = _Tty()
    assert announce_token(TokenChoice(SECRET, "random"), out) is None
    assert SECRET in out.getvalue()


def test_random_token_goes_to_a_0600_file_otherwise():
    """Piped or logged stdout gets the path of a 0600 file, never the token."""
    out = io.StringIO()
    path = announce_token(TokenChoice(SECRET, "random"), out)
    try:
        assert path is not None and SECRET not in out.getvalue() and str(path) in out.getvalue()
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
        assert path.read_text().strip() == SECRET
    finally:
        if path is not None:
            path.unlink()


@pytest.mark.parametrize("source", ["argument", "environment", "config"])
def test_chosen_token_is_never_printed(source):
    """A token the operator chose is not repeated, even on a terminal."""
    out = _Tty()
    assert announce_token(TokenChoice(SECRET, source), out) is None
    assert SECRET not in out.getvalue() and "from" in out.getvalue()


def _docker_cmd() -> list[str]:
    text = (REPO / "Dockerfile").read_text()
    m = re.search(r"^CMD (\[.*\])$", text, re.M)
    assert m, "Dockerfile has no exec-form CMD"
    return json.loads(m.group(1))


@pytest.mark.skipif(shutil.which("sh") is None, reason="needs a POSIX shell")
@pytest.mark.parametrize("token", [None, "", "   "])
def test_docker_cmd_refuses_without_token(token):
    """The image's CMD exits 2 with the -e MGEMU_TOKEN instruction when no token is set."""
    env = {"PATH": "/usr/bin:/bin"}
    if token is not None:
        env["MGEMU_TOKEN"] = token
    cmd = _docker_cmd()
    assert cmd[:2] == ["sh", "-c"] and "mgemu serve --host 0.0.0.0" in cmd[2]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert "-e MGEMU_TOKEN=" in res.stderr


def test_dockerfile_copies_no_top_level_config():
    """The image gets its config from the installed package, not a copied config/ folder."""
    text = (REPO / "Dockerfile").read_text()
    assert "COPY config" not in text and "COPY app ./app" in text
