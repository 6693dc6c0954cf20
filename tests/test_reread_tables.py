"""scripts/reread_tables.py on a hand-made results.md: the rows parsed, each sd taken at the top of its
rounding, the t interval and Welch's difference worked out by hand."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))

import reread_tables  # noqa: E402

TABLE = """# Results: preset quick

## itch-d1

| robot | IND normalized | OOD normalized | IND norm. mean return | OOD norm. mean return | IND scratches | OOD scratches |
|---|---|---|---|---|---|---|
| palm | 0.79 +- 0.20 | 0.87 +- 0.39 | 0.75 +- 0.15 [0.63, 0.90] | 0.80 +- 0.10 [0.42, 1.12] | 20.68 +- 4.74 | 12.89 +- 6.88 |
| palm+adapt | - | 0.22 +- 0.11 | - | 0.22 +- 0.11 [0.10, 0.31] | - | 5.00 +- 1.00 |
| rnn | 0.64 +- 0.18 | 0.74 +- 0.09 | 0.63 +- 0.20 [0.42, 0.80] | 0.60 +- 0.10 [0.63, 0.82] | 16.83 +- 6.17 | 10.56 +- 1.35 |
| zero robot | 0.00 | 0.00 | 0.00 [0.00, 0.00] | 0.00 [0.00, 0.00] | 0.00 | 0.00 |

| measure | split | better | worse | difference |
|---|---|---|---|---|
| normalized mean return | OOD | palm | rnn | 0.2 |
"""


def test_rows_are_parsed_from_the_learner_table_only():
    parsed = reread_tables.parse_results(TABLE)
    assert parsed["itch-d1"]["OOD"] == {"palm": (0.80, 0.10), "palm+adapt": (0.22, 0.11), "rnn": (0.60, 0.10), "zero robot": (0.0, 0.0)}
    assert parsed["itch-d1"]["IND"]["palm"] == (0.75, 0.15) and "palm+adapt" not in parsed["itch-d1"]["IND"]


def test_reread_by_hand():
    """OOD palm 0.80 and rnn 0.60, sd 0.10 + 0.005 over 3 seeds: se 0.105 / sqrt(3) = 0.0606, so palm's
    interval 0.80 +- 4.3027 * 0.0606 = [0.54, 1.06]; the difference 0.20 with se 0.0857 and Welch's df 4:
    0.20 +- 2.7764 * 0.0857 = [-0.038, +0.438]. palm+adapt is the same policy: no Welch row."""
    lines = reread_tables.reread(TABLE, 3)
    assert "| OOD | palm | 0.80 [0.54, 1.06] | - | - |" in lines
    rnn = next(line for line in lines if line.startswith("| OOD | rnn |"))
    assert "+0.200 [-0.038, +0.438]" in rnn
    assert next(line for line in lines if line.startswith("| OOD | palm+adapt |")).endswith("| - | - |")
    assert not any("zero robot" in line for line in lines)


def test_stand_in_has_the_stated_mean_and_sd():
    scores = reread_tables.stand_in(0.7, 0.2, 5)
    assert scores.mean() == pytest.approx(0.7) and scores.std(ddof=1) == pytest.approx(0.2)
