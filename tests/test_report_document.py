"""The report document: HTML tables align text left and numbers right."""

from __future__ import annotations

import re

import pytest

from wrenchcal.report.document import Document, is_number


@pytest.mark.parametrize("cell", ["0.1234", "–", "12.3 ± 0.4", "≤ 0.001", "0.2771 / 0.3206 / 0.0157", "1e-05", "+1.23", "40,000", "3/20", "86.43 %"])
def test_numbers_read_as_numbers(cell) -> None:
    assert is_number(cell)


@pytest.mark.parametrize("cell", ["yes", "Ω_w before", "∞ (still rank-deficient)", "**no**", "q1_mm", "O1", "", "redundant: scale"])
def test_text_reads_as_text(cell) -> None:
    assert not is_number(cell)


def test_html_tables_align_text_left_and_numbers_right() -> None:
    doc = Document("t")
    doc.table(["set", "mean", "paper mean / max", "converged"], [["Ω_w before", "10.9", "8.9 / 20.8", "yes"], ["Ω_w after", "–", "0.286 / 0.47", "**no**"]])
    html = doc.to_html()
    assert '<th>set</th><th class="num">mean</th><th class="num">paper mean / max</th><th>converged</th>' in html
    assert re.search(r'<td>Ω_w before</td><td class="num">10.9</td><td class="num">8.9 / 20.8</td><td>yes</td>', html)
    assert '<td class="num">–</td>' in html and "<td><b>no</b></td>" in html
    assert "text-align:left" in html and ".num{text-align:right" in html
