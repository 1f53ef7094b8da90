"""Fixtures: the sdftrack command (the bindings are checked against it) and the mini suite."""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="session")
def sdftrack_bin() -> Path:
    """The sdftrack binary: $SDFTRACK_BIN, else target/release/sdftrack of the repository."""
    p = Path(os.environ.get("SDFTRACK_BIN", ROOT / "target" / "release" / "sdftrack"))
    if not p.is_file():
        pytest.fail(f"{p}: no sdftrack binary; build it (cargo build --release) or set SDFTRACK_BIN")
    return p


@pytest.fixture(scope="session")
def cli(sdftrack_bin):
    """Runs the command; returns the completed process (check=False: tests look at errors)."""

    def run(*args, cwd=None, check=True):
        r = subprocess.run([str(sdftrack_bin), *map(str, args)], cwd=cwd, capture_output=True, text=True)
        if check and r.returncode != 0:
            raise AssertionError(f"sdftrack {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stderr}")
        return r

    return run


@pytest.fixture(scope="session")
def mini(tmp_path_factory, cli) -> Path:
    """The mini suite (3 simulated tracklets of 20 frames) and a manifest of it."""
    d = tmp_path_factory.mktemp("mini")
    cli("simulate", "--suite", "mini", "--out", d / "suite")
    logs = sorted(p.name for p in (d / "suite").glob("*.mcap"))
    assert len(logs) == 3, logs
    (d / "suite" / "manifest.tsv").write_text("".join(f"{n}\n" for n in logs))
    return d / "suite"
