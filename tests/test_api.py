"""The Python API: what ``wrenchcal`` exports, and the README's worked example, run as written."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

import wrenchcal

README = Path(__file__).resolve().parents[1] / "README.md"


def test_every_public_name_resolves_and_all_lists_them() -> None:
    assert set(wrenchcal.__all__) == {"__version__", *wrenchcal._EXPORTS}
    for name in wrenchcal.__all__:
        assert getattr(wrenchcal, name) is not None, name
    assert issubclass(wrenchcal.InputError, wrenchcal.WrenchcalError) and issubclass(wrenchcal.CalibrationFailed, wrenchcal.WrenchcalError)
    from wrenchcal.plan import make_plan

    assert wrenchcal.make_plan is make_plan
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        wrenchcal.nope  # noqa: B018


def test_import_wrenchcal_stays_cheap() -> None:
    # the names load their modules on first use: the command line's start-up does not pay for scipy
    code = "import sys, wrenchcal; print(sorted(m for m in ('scipy', 'wrenchcal.calibrate', 'wrenchcal.plan') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def readme_python_example() -> str:
    """The first ```python block of the README's "Python API" section."""
    text = README.read_text(encoding="utf-8")
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "README's Python API section has no python block"
    return blocks[0]


def test_readme_example_uses_only_exported_names() -> None:
    used = set(re.findall(r"wrenchcal\.(\w+)\(", readme_python_example()))
    assert used and used <= set(wrenchcal.__all__), used - set(wrenchcal.__all__)


@pytest.mark.slow
def test_readme_python_example_runs(tmp_path: Path) -> None:
    code = readme_python_example()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(wrenchcal.__file__).parents[1]), os.environ.get("PYTHONPATH", "")]))
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "configurations, total move time" in run.stdout
    assert (tmp_path / "calibrated.json").is_file()


def test_analysis_results_have_status_message_and_as_dict() -> None:
    import json

    import numpy as np

    from wrenchcal.design import select_configurations
    from wrenchcal.identifiability import identifiable_parameters

    rng = np.random.default_rng(0)
    jac = rng.normal(size=(60, 5))
    jac[:, 4] = 2.0 * jac[:, 0]  # redundant
    jac[:, 2] = 0.0  # no effect
    ident = identifiable_parameters(jac, ["a", "b", "c", "d", "e"])
    assert ident.success and ident.status == "ok" and ident.message.startswith("3 of 5 parameters identifiable")
    document = json.loads(json.dumps(ident.as_dict({"c": "no effect at all"})))
    assert list(document) == ["rank", "identifiable", "eliminated", "condition_before", "condition_after", "singular_values"]
    assert document["eliminated"][0] == {"name": "c", "reason": "no effect", "condition_after": None, "why": "no effect at all"}

    selection = select_configurations(rng.normal(size=(40, 6, 3)), 5, index="O1", rng=np.random.default_rng(1))
    assert selection.success and selection.status == selection.stop_reason and selection.message.startswith("O1 = ")
    assert list(json.loads(json.dumps(selection.as_dict()))) == ["index", "chosen_pool_rows", "history", "final_indices", "iterations", "stop_reason"]
