"""Fixtures: a real `praxis serve` on 127.0.0.1:0 (and one that requires a token), started
from the binary the Rust build made ($PRAXIS_BIN, else the repository's target/debug)."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]


def praxis_bin() -> str:
    candidates = [os.environ.get("PRAXIS_BIN")]
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    candidates += [str(target / "debug" / "praxis-node"), str(target / "debug" / "praxis")]
    for candidate in candidates:
        if candidate and Path(candidate).is_file():
            return candidate
    pytest.fail(f"no praxis binary: set PRAXIS_BIN or build the workspace (looked in {target / 'debug'})")


class Server:
    """A `praxis serve` child and the address it serves on."""

    def __init__(self, root: Path, *args: str, env=None, skills_root: Path | None = None):
        self.root = root
        self.runs = root / "runs"
        skills = str(skills_root or root)
        command = [praxis_bin(), "serve", "--bind", "127.0.0.1:0", "--runs-root", str(self.runs), "--skills-root", skills, *args]
        self.process = subprocess.Popen(command, stdout=subprocess.PIPE, text=True, env=env, cwd=root)
        line = []
        reader = threading.Thread(target=lambda: line.append(self.process.stdout.readline()), daemon=True)
        reader.start()
        reader.join(timeout=60)
        if not line or not line[0].startswith("serving on "):
            self.process.kill()
            raise RuntimeError(f"praxis serve printed {line!r} instead of its address")
        self.address = line[0].strip().removeprefix("serving on ")

    def close(self) -> None:
        # SIGINT: the server stops its runs and exits.
        self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise


@pytest.fixture(scope="session")
def server(tmp_path_factory):
    served = Server(tmp_path_factory.mktemp("serve"))
    yield served
    served.close()


@pytest.fixture(scope="session")
def token_server(tmp_path_factory):
    root = tmp_path_factory.mktemp("serve-token")
    (root / "token").write_text("the-right-token-of-this-test\n")
    env = {k: v for k, v in os.environ.items() if k != "PRAXIS_TOKEN"}
    served = Server(root, "--token-file", str(root / "token"), env=env)
    served.token_file = root / "token"
    yield served
    served.close()


@pytest.fixture(scope="session")
def tls_server(tmp_path_factory):
    """`praxis serve` with the repository's test certificate (tests/fixtures/tls)."""
    tls = REPO / "tests" / "fixtures" / "tls"
    served = Server(tmp_path_factory.mktemp("serve-tls"), "--tls-cert", str(tls / "server.pem"), "--tls-key", str(tls / "server.key"))
    served.ca = tls / "ca.pem"
    yield served
    served.close()
