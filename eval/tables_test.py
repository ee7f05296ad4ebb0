"""Tables: per-method means over ok items, rows in the order the methods were asked for."""

import json

from eval.tables import build_tables, group_means, verdict_table, write_tables


def _row(method, motion, float_cm, status="ok"):
    return {"key": f"{motion}|adult-male|{method}|0", "method": method, "status": status, "float_cm": float_cm}


ROWS = [_row("simple-g", "walk", 1.0), _row("simple", "walk", 3.0), _row("humos", "walk", 2.0),
        _row("simple", "run", 5.0), _row("humos", "run", None), _row("simple-g", "run", 9.0, status="failed")]


def test_means_skip_failed_items_and_missing_values():
    means = group_means(ROWS, ["float_cm"])
    assert means["simple"] == {"float_cm": 4.0, "items": 2}
    assert means["simple-g"] == {"float_cm": 1.0, "items": 1}  # the failed run item is left out
    assert means["humos"] == {"float_cm": 2.0, "items": 2}  # None is no value, not zero


def test_rows_follow_the_requested_method_order(tmp_path):
    order = ("simple", "simple-g", "humos", "source")  # source was asked for but has no items
    assert list(group_means(ROWS, ["float_cm"], order=order)) == ["simple", "simple-g", "humos"]
    table = build_tables(ROWS, order)["tab1"]
    lines = [line.split("|")[1].strip() for line in table.splitlines() if line.startswith("| ")]
    assert lines == ["method", "simple", "simple-g", "humos"]
    write_tables(ROWS, tmp_path, order=order)
    assert list(json.loads((tmp_path / "summary.json").read_text())["by_method"]) == ["simple", "simple-g", "humos"]
    assert list(group_means(ROWS, ["float_cm"])) == ["simple-g", "simple", "humos"]  # no order: as first seen


def test_verdict_table_counts_plausible_items_and_the_most_frequent_failure():
    rows = [{"method": "simple", "identity": "tall-male", "status": "ok", "verdict_plausible": p, "verdict_failed": f}
            for p, f in ((True, ""), (False, "penetrate_cm,contact_slide_cm_s"), (False, "penetrate_cm"),
                         (True, ""))]
    rows += [{"method": "humos", "identity": "tall-male", "status": "ok", "verdict_plausible": True,
              "verdict_failed": ""},
             {"key": "x", "method": "humos", "identity": "tall-male", "status": "failed"}]
    table = verdict_table(rows, order=("humos", "simple"))
    lines = [[c.strip() for c in line.split("|")[1:-1]] for line in table.splitlines() if line.startswith("| ")]
    assert lines[1:] == [["humos", "tall-male", "1", "100.0", "–"],
                         ["simple", "tall-male", "4", "50.0", "penetrate_cm (2)"]]
    assert "verdict" in build_tables(rows) and "verdict" not in build_tables(ROWS)
