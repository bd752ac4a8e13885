"""``stewart system build``: the shipped system files from the current FMUs, reproducibly.

Text (committed; tests/test_system_files.py checks it equals a fresh generation):
  examples/closed_loop_ssp/SystemStructure.ssd    the SSP's system structure (the unpacked package)
  examples/closed_loop_osp/OspSystemStructure.xml the OSP system structure
Binaries (written here, not committed: .gitignore):
  examples/closed_loop_ssp/resources/*.fmu        the four FMUs the SSD names
  examples/closed_loop.ssp                        the SSP package: the SSD and resources/ in one zip
  examples/closed_loop_osp/*.fmu                  the FMUs next to the OSP file
The FMUs are (re)built first when stale (fmu.models for the three loop FMUs, fmu.build for the
inverse FMU)."""

from __future__ import annotations

import shutil
from pathlib import Path

from systems import osp, ssp
from systems.loop import BUILD_NAMES, COMPONENTS, Loop, make_loop

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
SSP_DIR = EXAMPLES / "closed_loop_ssp"
SSP_FILE = EXAMPLES / "closed_loop.ssp"
OSP_DIR = EXAMPLES / "closed_loop_osp"

DESCRIPTION = ("Closed loop of a 6-UPS Stewart platform (stewart-fmu, docs/system.md): a pose source, the inverse "
               "dynamics as feedforward, a leg-space PD controller and the forward-dynamics plant")


def shipped_loop() -> Loop:
    """The shipped system: the reference platform, the default point-to-point move, the documented gains."""
    return make_loop()


def texts(loop: Loop | None = None) -> dict[Path, str]:
    """The committed text files, path -> content."""
    loop = loop or shipped_loop()
    return {SSP_DIR / ssp.SSD_NAME: ssp.write_ssd(loop, DESCRIPTION), OSP_DIR / osp.FILE_NAME: osp.write_osp(loop)}


def ensure_fmus(log=print, force: bool = False, out_dir: Path | None = None) -> dict[str, Path]:
    """instance -> the FMU file in ``out_dir`` (default fmu/build), each (re)built when missing or stale."""
    from fmu import build as inverse_build
    from fmu import models

    out = {}
    for instance, name in BUILD_NAMES.items():
        if name is None:
            target = inverse_build.fmu_path() if out_dir is None else inverse_build.fmu_path(out_dir)
            if force or inverse_build.is_stale(target):
                log(f"building {target.name} ...")
                target = inverse_build.build_fmu() if out_dir is None else inverse_build.build_fmu(out_dir)
            out[instance] = Path(target)
        else:
            if force or models.is_model_stale(name, models.model_fmu_path(name, out_dir)):
                log(f"building {COMPONENTS[instance]}.fmu ...")
            out[instance] = Path(models.build_model_fmu(name, out_dir=out_dir, force=force))
    return out


def is_built() -> bool:
    """Every shipped binary is there and holds the current FMUs (none of the four stale)."""
    from fmu import build as inverse_build
    from fmu import models

    fmus = {}
    for instance, name in BUILD_NAMES.items():
        path = Path(inverse_build.fmu_path() if name is None else models.model_fmu_path(name))
        if inverse_build.is_stale(path) if name is None else models.is_model_stale(name, path):
            return False
        fmus[instance] = path
    if not SSP_FILE.is_file():
        return False
    for instance, model in COMPONENTS.items():
        current = fmus[instance].read_bytes()
        for copy in (SSP_DIR / ssp.resource(instance), OSP_DIR / f"{model}.fmu"):
            if not copy.is_file() or copy.read_bytes() != current:
                return False
    return True


def _copy(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    if not dst.exists() or dst.read_bytes() != src.read_bytes():
        shutil.copyfile(src, dst)


def build(log=print, force: bool = False) -> dict[str, Path]:
    """Write every shipped system file (text and binaries); returns name -> path."""
    fmus = ensure_fmus(log, force)
    written = {}
    for path, text in texts().items():
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists() or path.read_text() != text:
            path.write_text(text)
        written[path.name] = path
    for instance, model in COMPONENTS.items():
        _copy(fmus[instance], SSP_DIR / ssp.resource(instance))
        _copy(fmus[instance], OSP_DIR / f"{model}.fmu")
    written["ssp"] = ssp.pack((SSP_DIR / ssp.SSD_NAME).read_text(), fmus, SSP_FILE)
    return written


def write_package(loop: Loop, fmus: dict[str, Path], out: Path) -> Path:
    """An SSP package of ``loop`` at ``out`` (tests, benchmarks, the compatibility matrix)."""
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    return ssp.pack(ssp.write_ssd(loop, DESCRIPTION), fmus, Path(out))


def write_osp_dir(loop: Loop, fmus: dict[str, Path], out_dir: Path) -> Path:
    """An OSP system structure of ``loop`` in ``out_dir`` with the FMUs beside it; returns the XML file."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for instance, model in COMPONENTS.items():
        _copy(Path(fmus[instance]), out_dir / f"{model}.fmu")
    path = out_dir / osp.FILE_NAME
    path.write_text(osp.write_osp(loop))
    return path
