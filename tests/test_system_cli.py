"""`stewart system run` (issue 23): the tracking table per engine, the status segments of a pose
beyond the stroke, the logs; a missing engine package, a bad file or a bad option is one line and
exit 2, never a traceback."""

from __future__ import annotations

import importlib.util
import json
import tempfile
from pathlib import Path

import pytest
from model_fmu_support import session_fmu_dir

from pipelines import cli
from systems.build import ensure_fmus, write_osp_dir, write_package
from systems.loop import make_loop


@pytest.fixture(scope="module")
def files():
    # the FMUs in the session's folder shared by the test_system_* modules (each built once)
    fmus = ensure_fmus(log=lambda m: None, out_dir=session_fmu_dir())
    out = Path(tempfile.mkdtemp(prefix="stewart-system-cli-"))
    return write_package(make_loop(), fmus, out / "closed_loop.ssp"), write_osp_dir(make_loop(), fmus, out / "osp")


def _main(argv, monkeypatch, capsys):
    monkeypatch.setenv("STEWART_NO_ISOLATION", "1")     # in this process: the monkeypatches apply
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_run_prints_the_table_per_engine_and_writes_the_logs(files, tmp_path, monkeypatch, capsys):
    ssp, _ = files
    code, out, err = _main(["system", "run", str(ssp), "--engine", "libcosim,ecos", "--trajectory", "sine",
                            "--traj-opt", "frequency=1,1,1,1,1,1", "--stop", "0.5", "-o", str(tmp_path)],
                           monkeypatch, capsys)
    assert code == 0, err
    rows = {w[0]: w for w in (ln.split() for ln in out.splitlines()) if w and w[0] in ("libcosim", "ecos")}
    assert set(rows) == {"libcosim", "ecos"}
    assert rows["libcosim"][1] == rows["ecos"][1] == "1001"                 # points: t0 and 1000 steps
    assert 0.0 < float(rows["libcosim"][2]) <= 1.0 and 0.0 < float(rows["libcosim"][3]) <= 0.05
    assert rows["libcosim"][2:4] == rows["ecos"][2:4] and rows["libcosim"][4] == "ok"
    for engine in ("libcosim", "ecos"):            # the logs (pipelines.system_log, or summary.json alone)
        summary = json.loads((tmp_path / engine / "summary.json").read_text())
        assert summary["tracking"]["max_position_error_mm"] == pytest.approx(float(rows[engine][2]), abs=1e-4)


def test_a_pose_beyond_the_stroke_is_reported_where(files, tmp_path, monkeypatch, capsys):
    ssp, _ = files
    code, out, err = _main(["system", "run", str(ssp), "--trajectory", "p2p", "--traj-opt", "end=0,0,1.0,0,0,0",
                            "--traj-opt", "move=1", "--traj-opt", "hold=0.25", "--feedback-only", "-o", str(tmp_path)],
                           monkeypatch, capsys)
    assert code == 0, err
    line = next(ln for ln in out.splitlines() if ln.startswith("libcosim"))
    assert line.split()[1] == "3001"                                        # it ran to the stop time
    start, end = (float(x) for x in line.split("inverse ")[1].split(" s:")[0].split("-"))
    assert 1.0 < start < 1.25 and end == 1.5                                # the move crosses 1.05 m legs there
    assert "inverse" in line and "leg length outside the stroke (legs 1, 2, 3, 4, 5, 6)" in line
    assert (tmp_path / "summary.json").is_file()


@pytest.mark.parametrize("args,expect", [
    (["/nonexistent/x.ssp"], "no such system file: /nonexistent/x.ssp"),
    (["SSP", "--engine", "libcosim,cosim"], "unknown engine 'cosim'"),
    (["SSP", "--step", "-1"], "--step: must be a finite number > 0, got -1.0"),
    (["SSP", "--stop", "nan"], "--stop: must be a finite number > 0, got nan"),
    (["SSP", "--traj-opt", "move=1"], "--traj-opt needs --trajectory"),
    (["SSP", "--trajectory", "sine", "--traj-opt", "frequency=-1,1,1,1,1,1"], "frequencies must be >= 0"),
    (["SSP", "--kp", "-5"], "--kp: must be >= 0, got -5.0"),
    (["SSP", "--trajectory", "spiral"], "unknown trajectory 'spiral'"),
    (["SSP", "--trajectory", "csv:/nonexistent/t.csv"], "/nonexistent/t.csv"),
    (["SSP", "--stop", "1e9"], "steps (1 to 10^7)"),
    (["OSP", "--engine", "ecos"], "Ecos loads SSP packages, not OSP files"),
    (["DAMAGED"], "cannot read the system description"),
])
def test_bad_input_is_one_line_and_exit_2(files, tmp_path, monkeypatch, capsys, args, expect):
    ssp, osp = files
    damaged = tmp_path / "damaged.ssp"
    damaged.write_bytes(b"PK\x03\x04 not a zip")
    subst = {"SSP": str(ssp), "OSP": str(osp), "DAMAGED": str(damaged)}
    code, out, err = _main(["system", "run", *(subst.get(a, a) for a in args), "-o", str(tmp_path / "o")],
                           monkeypatch, capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stewart system: error: ") and expect in lines[0], err


@pytest.mark.parametrize("engine,module", [("libcosim", "libcosimpy"), ("ecos", "ecospy")])
def test_a_missing_engine_names_the_extra(files, tmp_path, monkeypatch, capsys, engine, module):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == module else real(name, *a))
    code, out, err = _main(["system", "run", str(files[0]), "--engine", engine, "-o", str(tmp_path)],
                           monkeypatch, capsys)
    assert code == 2
    assert err.strip() == (f"stewart system: error: --engine {engine} needs the [system] extra (the co-simulation "
                           f"engines of stewart system run; missing {module}): pip install -e '.[system]'")


def test_a_run_is_never_written_over_another(files, tmp_path, monkeypatch, capsys):
    (tmp_path / "summary.json").write_text("{}")
    code, out, err = _main(["system", "run", str(files[0]), "--stop", "0.01", "-o", str(tmp_path)], monkeypatch, capsys)
    assert code == 2 and "exists and is not an empty directory" in err and len(err.strip().splitlines()) == 1
    assert (tmp_path / "summary.json").read_text() == "{}"


def test_an_engine_ending_the_run_is_exit_1_with_its_message(files, tmp_path, monkeypatch, capsys):
    from systems.loop import Loop

    shipped = make_loop()
    params = {**shipped.parameters, "inverse": {**shipped.parameters["inverse"], "infeasible_pose_policy": 0}}
    fmus_dir = session_fmu_dir()
    package = write_package(Loop(params, shipped.step_s, shipped.stop_s), ensure_fmus(lambda m: None, out_dir=fmus_dir),
                            tmp_path / "discard.ssp")
    code, out, err = _main(["system", "run", str(package), "--trajectory", "p2p", "--traj-opt", "end=0,0,1.0,0,0,0",
                            "-o", str(tmp_path / "out")], monkeypatch, capsys)
    assert code == 1
    assert "ended at t = " in next(ln for ln in out.splitlines() if ln.startswith("libcosim"))
    message = next(ln for ln in out.splitlines() if "libcosim ended the run" in ln).strip()
    assert "Step not complete" in message and err.strip() == f"stewart system: FMU error: {message}"
    assert (tmp_path / "out" / "summary.json").is_file()        # the points up to there are logged


def test_the_shipped_examples_are_built_on_first_run_and_nothing_else_is(tmp_path, monkeypatch, capsys):
    """`stewart system run examples/closed_loop.ssp` on a fresh clone (the binaries are not committed)
    builds them first, also through the unpacked directories and their files; a system file of the
    user's is never built over, and a shipped loop that is built and current is not rebuilt."""
    from systems import build
    from systems import cli as system_cli

    built = []
    monkeypatch.setattr(build, "build", lambda log=print, force=False: built.append(force) or {})
    monkeypatch.setattr(build, "is_built", lambda: False)
    shipped = [build.SSP_FILE, build.SSP_DIR, build.SSP_DIR / "SystemStructure.ssd", build.OSP_DIR,
               build.OSP_DIR / "OspSystemStructure.xml"]
    for path in shipped:
        system_cli._build_shipped_if_needed(path)
    assert len(built) == len(shipped)
    assert "stewart system build" in capsys.readouterr().err
    mine = tmp_path / "closed_loop.ssp"
    mine.write_bytes(b"")
    system_cli._build_shipped_if_needed(mine)
    assert len(built) == len(shipped)
    monkeypatch.setattr(build, "is_built", lambda: True)
    system_cli._build_shipped_if_needed(build.SSP_FILE)
    assert len(built) == len(shipped)


def test_an_unpacked_system_without_one_of_its_fmus_names_it(files, tmp_path, monkeypatch, capsys):
    """libcosim's own message for a missing FMU names a zip error; the run names the component."""
    import shutil

    osp_dir = tmp_path / "osp"
    shutil.copytree(files[1].parent if files[1].is_file() else files[1], osp_dir)
    (osp_dir / "StewartController.fmu").unlink()
    code, out, err = _main(["system", "run", str(osp_dir), "-o", str(tmp_path / "o")], monkeypatch, capsys)
    assert code == 2
    assert err.strip() == (f"stewart system: error: {osp_dir}: the FMU of component 'controller' "
                           f"({osp_dir / 'StewartController.fmu'}) is missing (`stewart system build` writes the "
                           "shipped loop's)")
