"""Tables: per-method means over ok items, rows in the order the methods were asked for."""

import json

from eval.tables import build_tables, group_means, write_tables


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
