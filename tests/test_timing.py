"""timing.json per invocation (experiments.timing): totals, overlap and merging worked out by hand."""
import json
import shutil

import pytest

from experiments.records import export_results
from experiments.timing import (LEGACY_ID, TIMING_FILE, Invocation, busy_seconds, merge_invocations,
                                read_invocations, timing_totals, write_timing)

PEAK = "peak RSS MB (largest job)"


def _entry(started, ended, train, peak):
    return {"started": started, "ended": ended, "workers": 1, "stages": {"training and evaluation": train, PEAK: peak}}


def test_totals_sum_times_and_keep_the_largest_peak():
    invocations = {"a": _entry(0, 100, 90.0, 500.0), "b": _entry(200, 260, 50.0, 640.0)}
    assert timing_totals(invocations) == {"training and evaluation": 140.0, PEAK: 640.0}
    assert busy_seconds(invocations) == 160.0  # [0, 100] and [200, 260]: apart


def test_busy_seconds_count_overlapping_invocations_once():
    invocations = {"a": _entry(0, 100, 95.0, 1.0), "b": _entry(50, 120, 65.0, 1.0), "c": _entry(300, 310, 9.0, 1.0)}
    assert busy_seconds(invocations) == 130.0  # [0, 120] then [300, 310]
    assert busy_seconds({**invocations, LEGACY_ID: {"stages": {"populations": 1.0}}}) is None  # its times are unknown


def test_a_flat_legacy_file_reads_as_one_invocation(tmp_path):
    path = tmp_path / TIMING_FILE
    path.write_text(json.dumps({"populations": 1.5, "training and evaluation": 10.0}))
    assert read_invocations(str(path)) == {LEGACY_ID: {"stages": {"populations": 1.5, "training and evaluation": 10.0}}}
    assert read_invocations(str(tmp_path / "none.json")) == {}
    path.write_text("{\"populations\": 1")  # cut short
    with pytest.raises(ValueError, match="timing.json"):
        read_invocations(str(path))
    path.write_text(json.dumps({"invocations": {"x": {"no stages": 1}}}))
    with pytest.raises(ValueError, match="'invocations'"):
        read_invocations(str(path))


def test_an_invocation_records_beside_the_earlier_ones(tmp_path):
    write_timing(str(tmp_path / TIMING_FILE), {"old": _entry(0, 10, 8.0, 100.0)})
    invocation = Invocation(str(tmp_path), workers=2)
    invocation.record({"training and evaluation": 3.0})
    invocation.record({"training and evaluation": 5.0})  # rewritten as it goes, not added twice
    data = json.loads((tmp_path / TIMING_FILE).read_text())
    assert set(data["invocations"]) == {"old", invocation.id}
    assert data["training and evaluation"] == 13.0 and data[PEAK] == 100.0  # the totals beside
    assert data["invocations"][invocation.id]["workers"] == 2 and data["invocations"][invocation.id]["cpu"]


def test_merging_counts_each_invocation_once():
    dest = {"mlp": _entry(0, 50, 50.0, 1.0)}
    copy_a = {**dest, "palm": _entry(60, 130, 70.0, 1.0)}  # copied out of dest, run on
    copy_b = {**dest, "rnn": _entry(60, 120, 60.0, 1.0)}  # another copy, beside it
    merged = merge_invocations(merge_invocations(dest, copy_a), copy_b)
    assert set(merged) == {"mlp", "palm", "rnn"} and timing_totals(merged)["training and evaluation"] == 180.0
    assert busy_seconds(merged) == 120.0  # [0, 50] and [60, 130]
    later = {"palm": _entry(60, 200, 140.0, 1.0)}  # the same invocation, recorded further on
    assert merge_invocations(merged, later)["palm"]["stages"]["training and evaluation"] == 140.0
    assert merge_invocations(later, merged)["palm"]["stages"]["training and evaluation"] == 140.0  # never an older record


def test_export_merges_the_timing_of_two_copies_run_side_by_side(tmp_path):
    dest = tmp_path / "records"
    (dest / "populations").mkdir(parents=True)
    write_timing(str(dest / TIMING_FILE), {"mlp": _entry(0, 50, 50.0, 1.0)})
    for name, train in (("palm", 70.0), ("rnn", 60.0)):
        copy = tmp_path / name
        shutil.copytree(dest, copy)
        invocation = Invocation(str(copy), workers=1)
        invocation.record({"training and evaluation": train})
        export_results(str(copy), str(dest))
    data = json.loads((dest / TIMING_FILE).read_text())
    assert len(data["invocations"]) == 3 and data["training and evaluation"] == 180.0
