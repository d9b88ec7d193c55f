"""The docs stand alone: they cite the paper in full, no file outside the repository, and docs/api.md's example runs."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import wrenchcal

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api.md"
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]


@pytest.mark.parametrize("path", DOCS, ids=lambda p: p.name)
def test_docs_cite_no_file_outside_the_repository(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    assert not re.search(r"shared/|DESIGN\.md|seed/000", text), path
    for cited in re.findall(r"`((?:docs|src|tests|benchmarks)/[\w./-]+\.(?:md|py|json|toml))`", text):
        assert (ROOT / cited).is_file(), f"{path.name} cites {cited}, which is not in the repository"


@pytest.mark.parametrize("path", [ROOT / "README.md", ROOT / "docs" / "model.md"], ids=lambda p: p.name)
def test_the_paper_is_cited_in_full(path: Path) -> None:
    text = " ".join(path.read_text(encoding="utf-8").split())
    assert "Joubair, L. F. Zhao, P. Bigras and I. A. Bonev" in text and "Sensors* 16(6):798, 2016" in text


def api_example() -> str:
    blocks = re.findall(r"```python\n(.*?)```", API.read_text(encoding="utf-8"), flags=re.S)
    assert len(blocks) == 1
    return blocks[0]


def test_api_reference_lists_every_exported_name() -> None:
    text = API.read_text(encoding="utf-8")
    missing = [name for name in wrenchcal.__all__ if f"`{name}" not in text]
    assert not missing, missing


def test_api_example_uses_only_exported_names() -> None:
    used = set(re.findall(r"wrenchcal\.(\w+)\(", api_example()))
    assert {"get_robot", "make_plan", "read_recording", "calibrate_recording", "validate_recording"} <= used <= set(wrenchcal.__all__)


@pytest.mark.slow
def test_api_example_runs(tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(wrenchcal.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]))
    run = subprocess.run([sys.executable, "-c", api_example()], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert re.search(r"ok 30 configurations, total move time [\d.]+ s", run.stdout)
    assert "(30, 3) (30, 3, 3) (30, 6) True" in run.stdout
    assert (tmp_path / "rec.csv").is_file() and (tmp_path / "calibrated.json").is_file()
