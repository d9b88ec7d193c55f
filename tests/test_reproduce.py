"""`wrenchcal reproduce --quick` end to end: files, schema, recomputability, determinism."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from click.testing import CliRunner

from wrenchcal.cli import main
from wrenchcal.io import read_parameters, read_table
from wrenchcal.robots.medrue import MEDRUE_PARAMETERS

pytestmark = pytest.mark.slow  # two quick studies: about a minute

SCHEMA = Path(__file__).resolve().parents[1] / "docs" / "results_schema.json"


@pytest.fixture(scope="module")
def quick_runs(tmp_path_factory) -> tuple[Path, Path]:
    runner = CliRunner()
    outs = []
    for name in ("first", "second"):
        out = tmp_path_factory.mktemp(name)
        result = runner.invoke(main, ["reproduce", "--quick", "--seed", "7", "--out", str(out)])
        assert result.exit_code == 0, result.output
        outs.append(out)
    return outs[0], outs[1]


def test_results_validate_against_the_schema(quick_runs) -> None:
    results = json.loads((quick_runs[0] / "results.json").read_text())
    jsonschema.validate(results, json.loads(SCHEMA.read_text()))
    assert results["seed"] == 7 and results["settings"]["quick"] is True


def test_every_listed_file_exists(quick_runs) -> None:
    out = quick_runs[0]
    results = json.loads((out / "results.json").read_text())

    def names(node: object) -> list[str]:
        if isinstance(node, str):
            return [node]
        if isinstance(node, dict):
            return [n for value in node.values() for n in names(value)]
        return []

    listed = names(results["files"])
    assert len(listed) >= 20
    for name in listed:
        assert (out / name).is_file(), name
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(results["files"]["figures"])


def test_same_seed_gives_identical_files(quick_runs) -> None:
    first, second = quick_runs
    names = sorted(p.name for p in first.iterdir())
    assert names == sorted(p.name for p in second.iterdir())
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


def test_tables_recompute_from_the_csv_files(quick_runs) -> None:
    out = quick_runs[0]
    results = json.loads((out / "results.json").read_text())
    columns = ["after_position_mm", "before_position_mm", "predicted_rms_estimator_mm"]
    header = (out / "errors_target.csv").read_text().splitlines()[0].split(",")
    numbers, _, _ = read_table(out / "errors_target.csv", header)
    head = results["headline"]["target"]["position_mm"]
    assert np.mean(numbers["after_position_mm"]) == pytest.approx(head["after"]["mean"], rel=1e-12)
    assert np.max(numbers["before_position_mm"]) == pytest.approx(head["before"]["max"], rel=1e-12)
    assert np.sqrt(np.mean(numbers["predicted_rms_estimator_mm"] ** 2)) == pytest.approx(head["predicted_rms_estimator_mm"], rel=1e-12)
    for column in columns:
        assert column in numbers
    # the identified parameter file reads back and matches Table 1
    p = read_parameters(out / "params_identified.json", MEDRUE_PARAMETERS, "medrue")
    table1 = {row["name"]: row for row in results["table1"]}
    factor = MEDRUE_PARAMETERS.si_to_file_factor()
    for name, value, f in zip(MEDRUE_PARAMETERS.names, p, factor):
        assert value * f == pytest.approx(table1[name]["identified"], rel=1e-12, abs=1e-12)


def test_report_shows_the_paper_beside_ours(quick_runs) -> None:
    text = (quick_runs[0] / "report.md").read_text()
    results = json.loads((quick_runs[0] / "results.json").read_text())
    assert "0.2771" in text  # the paper's headline figure
    ours = results["headline"]["target"]["position_mm"]["after"]["mean"]
    verdict = "does not reach the paper's figure" if ours > 0.2771 else "The model reaches the paper's figure"
    assert verdict in text
    assert f"{ours:.3f} mm for this robot" in text
    assert "--quick study" in text


def test_report_figures_exist_and_say_what_they_show(quick_runs) -> None:
    """Every figure report.md links is a file of the run; Fig. 6 names the index that chose the red points; Figs 7-8 mark the paper's values."""
    out = quick_runs[0]
    markdown = (out / "report.md").read_text()
    linked = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", markdown)
    assert len(linked) >= 6 and all((out / name).is_file() for name in linked), linked
    results = json.loads((out / "results.json").read_text())
    assert f"DETMAX chose on {results['settings']['selection_index']}" in markdown
    assert markdown.count("the paper's mean and max (Table 3)") == 4  # Figs 7 and 8, each as alt text and caption
    assert "one point per robot" in markdown
