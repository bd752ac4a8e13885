"""What the client keeps of a study, and how the table reaches the disk: each finished case as a
summary (its row without the force-speed fronts) in a small fixed size, the study's fronts merged as
rows arrive, the results table streamed in row groups from the case files; the Arrow columns built
without pyarrow.array (which imports pandas) equal pyarrow's own; the Pillow charts draw where the
data are."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
import tracemalloc
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from sweeps import results
from sweeps.arrow import column
from sweeps.cluster import FRONT_COLUMNS, Summaries, run_cases
from sweeps.design import load_study
from sweeps.schema import sql_name

REPO = Path(__file__).resolve().parents[1]

STUDY = """
[study]
name = "stream"
step_size = 0.01
[trajectory]
spec = "{repo}/examples/p2p_yaw.toml"
hold = 0.1
[factors]
"platform.mass" = [30.0, 60.0, 90.0]
"trajectory.move" = [0.5, 1.0]
"variant" = ["full", "massless_legs"]
"""


@pytest.fixture(scope="module")
def ran(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("stream")
    path = tmp / "s.toml"
    path.write_text(textwrap.dedent(STUDY.format(repo=REPO)))
    study = load_study(path)
    return study, run_cases(None, study, None, tmp / "out")


def same(a, b) -> bool:
    return a == b or (isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b))


def test_a_summary_is_the_row_but_its_fronts_and_the_fronts_are_merged_exactly(ran):
    study, run = ran
    full = run.full_rows()
    assert len(full) == len(run.rows) == 12 and [r["case"] for r in full] == list(range(12))
    for summary, row in zip(run.rows, full, strict=True):
        assert set(summary) == set(row) - set(FRONT_COLUMNS)
        assert all(same(summary[k], row[k]) for k in summary), summary["case"]
    # the study's front per leg: the points of every case's front that no other point beats in both
    # speed and force (brute force over all of them)
    for i, key in enumerate(FRONT_COLUMNS):
        pts = np.vstack([np.asarray(r[key], dtype=float).reshape(-1, 2) for r in full])
        beaten = [np.any(np.all(pts >= p, axis=1) & np.any(pts > p, axis=1)) for p in pts]
        exact = sorted({tuple(p) for p, b in zip(pts, beaten, strict=True) if not b})
        assert run.fronts[i].tolist() == [list(p) for p in exact], key


def test_the_client_keeps_a_small_fixed_size_per_case(ran):
    """3000 finished cases of the example's size (six fronts of 16 points): the summaries take well under
    a tenth of the rows they keep (a whole row is about 30 KB in Python)."""
    _, run = ran
    template = run.full_rows()[0]

    def row(i: int) -> dict:          # a new row: its own float objects and lists, as json.loads makes them
        r = {k: (v * (1 + 1e-9 * i) if type(v) is float else v) for k, v in template.items()}
        r.update(case=i, case_id=f"{i:016x}", worker=f"host:{1000 + i}")
        for key in FRONT_COLUMNS:
            r[key] = [[float(16 * i + j), float(10_000 - j)] for j in range(16)]
        return r

    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        rows = [row(i) for i in range(300)]
        per_row = (tracemalloc.get_traced_memory()[0] - base) / 300
        del rows
        base = tracemalloc.get_traced_memory()[0]
        kept = Summaries()
        for i in range(3000):
            kept.add(row(i))
        per_summary = (tracemalloc.get_traced_memory()[0] - base) / 3000
    finally:
        tracemalloc.stop()
    assert per_row > 15_000
    assert per_summary < 1_500, f"{per_summary:.0f} B per case"
    assert len(kept) == 3000 and kept.get(f"{2999:016x}")["case"] == 2999


def test_a_small_study_run_here_holds_the_rows_its_case_files_hold(ran):
    """Its table is written from the rows in memory (:attr:`StudyRun.held_rows`): the very values a
    resumed run reads back from OUT/cases (same keys, same types: a list is no tuple there)."""
    _, run = ran
    disk = [r for chunk in run.store.table([r["case_id"] for r in run.rows]) for r in chunk]
    assert run.held_rows is not None and len(run.held_rows) == len(disk) == 12
    for held, read in zip(run.held_rows, disk, strict=True):
        assert set(held) == set(read)
        assert all(same(held[k], read[k]) and type(held[k]) is type(read[k]) for k in held), held["case"]


def test_the_table_streams_in_row_groups_from_the_case_files(ran, tmp_path):
    study, run = ran
    path = results.write_parquet(study, run.store.table([r["case_id"] for r in run.rows], group=5),
                                 tmp_path / "t.parquet")
    assert pq.ParquetFile(path).metadata.num_row_groups == 3            # 12 rows, 5 at a time
    table = pq.read_table(path)
    full = run.full_rows()
    # the columns as pyarrow itself makes them from the rows (its type inference, pa.array)
    columns, cells = results.table_rows(study, full)
    own = pa.table({sql_name(c): [r[c] for r in cells] for c in columns})
    for name in own.column_names:
        want = own[name]
        if want.type == pa.null():                       # all null: the table's kind is fixed by the study
            assert table[name].null_count == len(full), name
            continue
        assert table[name].type == want.type, name
        assert all(same(a, b) for a, b in zip(table[name].to_pylist(), want.to_pylist(), strict=True)), name
    assert table["leg3_force_speed"].to_pylist() == [r["leg3.force_speed"] for r in full]


@pytest.mark.parametrize(("kind", "values"), [
    ("float64", [1.5, None, math.nan, -math.inf, 0.0]),
    ("int64", [3, None, -(2 ** 62), 0]),
    ("bool", [True, None, False, True, True, False, False, True, True]),
    ("string", ["full", None, "", "µ-ü", "a|b"]),
    ("pairs", [[[0.1, 2.0], [0.3, 1.0]], None, [], [[1.0, 5.0]]]),
])
def test_arrow_columns_equal_pyarrows_own(kind, values):
    got = column(values, kind)
    want = pa.array(values, type=got.type)
    got.validate(full=True)
    assert got.null_count == want.null_count
    assert all(same(a, b) for a, b in zip(got.to_pylist(), want.to_pylist(), strict=True))


def test_the_study_command_never_imports_pandas_or_matplotlib(ran, tmp_path):
    """The payload-sized command's cost is its study, not pandas' import (pyarrow.array) or matplotlib's."""
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(STUDY.format(repo=REPO)))
    code = ("import sys; from sweeps.cli import main; rc = main(sys.argv[1:]); "
            "print(sorted(m for m in ('pandas', 'matplotlib', 'distributed') if m in sys.modules)); sys.exit(rc)")
    proc = subprocess.run([sys.executable, "-c", code, str(path), "--out", str(tmp_path / "out"), "-q",
                           "--crosscheck", "0"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "[]"
    assert pq.read_table(tmp_path / "out" / "results.parquet").num_rows == 12


def test_the_force_speed_chart_draws_each_leg_where_its_front_is(tmp_path):
    """Six one-point fronts (leg i: up to (i+1)/10 m/s, (6-i) 100 N): each leg's colour on its own
    staircase step, at the pixel the panel's linear map puts it; the map itself checked on a point."""
    from PIL import Image

    from sweeps.raster import Chart, limits

    fronts = [np.array([[0.1 * (i + 1), 100.0 * (6 - i)]]) for i in range(6)]
    path = results.plot_force_speed([], [], tmp_path / "fs.png", fronts)
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    (v0, v1), (f0, f1) = limits([0.1 * (i + 1) for i in range(6)], zero=True), limits([600.0], zero=True)
    left, top, right, bottom = 90, 40, 680, 440                        # the chart's panel box
    for i, hex_rgb in enumerate(results.LEG_COLOURS):
        rgb = np.array([int(hex_rgb[k:k + 2], 16) for k in (1, 3, 5)])
        x = left + (0.1 * i + 0.05 - v0) / (v1 - v0) * (right - left)   # on leg i's step, past leg i-1's end
        y = bottom - (100.0 * (6 - i) - f0) / (f1 - f0) * (bottom - top)
        patch = img[int(y) - 1:int(y) + 2, int(x) - 1:int(x) + 2]
        assert (np.abs(patch - rgb).sum(axis=2) < 60).any(), (hex_rgb, x, y)

    chart = Chart(200, 100)
    ax = chart.panel((20, 10, 180, 90), (0.0, 1.0), (0.0, 10.0))
    ax.points([0.25], [7.5], (255, 0, 0), radius=3)
    px = np.asarray(Image.open(chart.save(tmp_path / "p.png")).convert("RGB")).astype(int)
    red = np.argwhere((px[:, :, 0] > 200) & (px[:, :, 1] < 80) & (px[:, :, 2] < 80))
    y, x = red.mean(axis=0)
    assert abs(x - (20 + 0.25 * 160)) < 1.0 and abs(y - (90 - 0.75 * 80)) < 1.0
