"""Tables others can read: both Parquet tables have SQL identifiers for column names (a SQL engine takes
them unquoted), every column's unit and description in the schema, and the provenance -- the
project's revision, package versions, the seed and the SHA-256 of the input files -- in the file."""

from __future__ import annotations

import hashlib
import json
import re
import sqlite3
import subprocess
import textwrap
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from sweeps import results
from sweeps.cluster import run_cases
from sweeps.design import load_study

REPO = Path(__file__).resolve().parents[1]
IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def check_schema(table_path: Path) -> tuple[dict, dict]:
    schema = pq.read_schema(table_path)
    docs = {}
    for f in schema:
        assert IDENT.fullmatch(f.name), f.name
        meta = {k.decode(): v.decode() for k, v in (f.metadata or {}).items()}
        assert set(meta) == {"name", "unit", "description"}, f.name
        docs[f.name] = meta
    return docs, json.loads(schema.metadata[b"stewart_sweep"])


def test_results_table_schema_provenance_and_sql(tmp_path):
    sweep = tmp_path / "s.toml"
    sweep.write_text(textwrap.dedent("""
        [study]
        name = "tables"
        design = "sobol"
        samples = 4
        seed = 9
        step_size = 0.005
        [trajectory]
        spec = "traj.toml"
        [factors]
        "platform.mass" = { uniform = [30.0, 60.0] }
        "leg[*].lower.mass" = [1.0, 2.0]
        """))
    (tmp_path / "traj.toml").write_text('type = "p2p"\nmove = 0.1\nhold = 0.0\n')
    study = load_study(sweep)
    run = run_cases(None, study, None, tmp_path / "out")
    files = results.write_all(study, run.rows, tmp_path / "out", fronts=run.fronts, table=run.table())
    path = files["results table"]
    docs, prov = check_schema(path)
    assert docs["leg1_peak_force_N"] == {"name": "leg1.peak_force_N", "unit": "N", "description":
                                         "max |actuator force| of leg 1 over the steps with valid outputs"}
    assert docs["stroke_margin_m"]["unit"] == "m" and "past the end" in docs["stroke_margin_m"]["description"]
    assert docs["platform_mass"]["name"] == "platform.mass" and docs["platform_mass"]["unit"] == "kg"
    assert docs["leg_all_lower_mass"]["name"] == "leg[*].lower.mass"
    assert docs["case_index"]["name"] == "case"                                  # CASE is a SQL keyword
    assert all(d["description"] for n, d in docs.items()), [n for n, d in docs.items() if not d["description"]]
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REPO, capture_output=True, text=True).stdout.strip()
    assert prov["revision"].startswith(head) and prov["seed"] == 9 and prov["design"] == "sobol"
    assert prov["packages"]["numpy"] == np.__version__
    assert prov["inputs"]["sweep_file"]["sha256"] == sha256(sweep)
    assert prov["inputs"]["trajectory_file"]["sha256"] == sha256(tmp_path / "traj.toml")

    # SQL without quoting: the table in SQLite under the file's own column names
    table = pq.read_table(path)
    db = sqlite3.connect(":memory:")
    db.execute(f"CREATE TABLE results ({', '.join(table.column_names)})")
    db.executemany(f"INSERT INTO results VALUES ({', '.join('?' * table.num_columns)})",
                   [tuple(json.dumps(v) if isinstance(v, list) else v for v in r.values())   # SQLite has no lists
                    for r in table.to_pylist()])
    got = db.execute("SELECT case_index, leg1_peak_force_N, platform_mass FROM results "
                     "WHERE NOT violation AND leg_all_lower_mass > 1.5 ORDER BY case_index").fetchall()
    expected = [(r["case"], r["leg1.peak_force_N"], r["platform.mass"]) for r in run.rows
                if not r["violation"] and r["leg[*].lower.mass"] > 1.5]
    assert got == expected and len(got) >= 1


def test_workspace_table_schema_and_provenance(tmp_path):
    from sweeps.workspace import load_workspace, run_workspace, write_workspace

    ws_file = tmp_path / "ws.toml"
    ws_file.write_text('[workspace]\n[workspace.grid]\nx = { from = -0.05, to = 0.05, num = 3 }\n'
                       '[workspace.envelope]\nvelocity = [0.1, 0, 0, 0, 0, 0]\n')
    ws = load_workspace(ws_file)

    from sweeps.cluster import connect

    with connect(None, 1) as client:
        res = run_workspace(client, ws)
    path = write_workspace(ws, res, tmp_path / "out")["workspace table"]
    docs, prov = check_schema(path)
    assert docs["leg3_required_force_N"]["unit"] == "N" and docs["x"]["unit"] == "m"
    assert "envelope" in docs["leg3_required_force_N"]["description"]
    assert prov["inputs"]["workspace_file"]["sha256"] == sha256(ws_file)
    assert prov["velocity_points"] == "exact"
