"""The closed loop's native FMUs beside the inverse one: build them, tell whether a built one is stale.

    build_model_fmu("plant")        -> fmu/build/StewartPlatformPlant.fmu
    build_model_fmu("controller")   -> fmu/build/StewartController.fmu
    build_model_fmu("pose_source")  -> fmu/build/StewartPoseSource.fmu

Each is built like the inverse FMU (:func:`fmu.build.build_fmu`: the same FMI 2.0 framework
``fmu/native/fmu_framework.c`` + ``fw_common.c``, the same flags, toolchains, reproducible archive and
source-hash GUID) from its model file and its interface table: ``fmu/native/<model>/<model>_model.c``,
``fmu/<model>_interface.py``, which generates modelDescription.xml and the model's
``fmu/native/<model>/sp_variables.h`` (its own include directory: the framework includes
"sp_variables.h" and each model gets its own).  docs/plant.md describes the three.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

from .fmi_versions import FMI2, FMI3, FmiVersion

FMU_DIR = Path(__file__).resolve().parent
NATIVE_DIR = FMU_DIR / "native"


@dataclass(frozen=True)
class NativeModel:
    """One closed-loop FMU: its name (``plant``), interface module (``plant_interface``), model
    file under ``fmu/native/<name>/``, whether it links the stewart_core kernel."""

    name: str
    interface_module: str
    c_source: str
    uses_kernel: bool

    def interface(self):
        """Its :class:`fmu.model_interface.ModelInterface`."""
        return importlib.import_module(f"fmu.{self.interface_module}").interface()

    @property
    def model_identifier(self) -> str:
        return self.interface().model_identifier

    @property
    def source_dir(self) -> Path:
        """The model's own folder: its C file and its generated sp_variables.h."""
        return NATIVE_DIR / self.name

    @property
    def header_path(self) -> Path:
        return self.source_dir / "sp_variables.h"


MODELS: dict[str, NativeModel] = {
    "plant": NativeModel("plant", "plant_interface", "plant_model.c", uses_kernel=True),
    "controller": NativeModel("controller", "controller_interface", "controller_model.c", uses_kernel=False),
    "pose_source": NativeModel("pose_source", "pose_source_interface", "pose_source_model.c", uses_kernel=False),
}
#: The names build_model_fmu accepts (``stewart build-fmu --model``: these, ``all``, or the inverse FMU by default).
MODEL_NAMES = tuple(MODELS)


def native_model(name: str) -> NativeModel:
    """The :class:`NativeModel` called ``name``; ValueError naming the choices otherwise."""
    if name not in MODELS:
        raise ValueError(f"unknown model {name!r}: use one of {', '.join(MODEL_NAMES)}")
    return MODELS[name]


def model_fmu_path(name: str, out_dir: str | Path | None = None, fmi: FmiVersion = FMI2) -> Path:
    """Where :func:`build_model_fmu` writes the FMU of ``name``: ``<out_dir>/<modelIdentifier>.fmu``
    (``fmi`` :data:`fmu.fmi_versions.FMI3`: ``<modelIdentifier>-fmi3.fmu``; default FMI 2.0)."""
    from .build import DEFAULT_OUT_DIR

    return Path(DEFAULT_OUT_DIR if out_dir is None else out_dir) / \
        f"{native_model(name).model_identifier}{fmi.fmu_suffix}.fmu"


def is_model_stale(name: str, fmu: str | Path | None = None, all_platforms: bool | None = None,
                   fmi: FmiVersion = FMI2) -> bool:
    """True if the FMU of ``name`` (default: its :func:`model_fmu_path`) is missing or was built from other
    sources; with ``all_platforms`` given, also if it holds another set of binaries."""
    from . import build

    native_model(name)
    fmu = model_fmu_path(name, fmi=fmi) if fmu is None else Path(fmu)
    want = None if all_platforms is None else ("all" if all_platforms else "host")
    return build.is_stale(fmu, "native", want, name, fmi)


def build_model_fmu(name: str, all_platforms: bool = False, out_dir: str | Path | None = None,
                    force: bool = False, fmi: FmiVersion = FMI2) -> Path:
    """Build the FMU of ``name`` (``plant``, ``controller``, ``pose_source``) into ``out_dir`` (default
    fmu/build), or reuse the one there if it is up to date (the staleness check of the inverse FMU:
    its GUID is the hash of the current sources and toolchains); returns its path.  ``all_platforms``:
    linux64, win64 and darwin64 with zig, else this machine's binary only.  ``fmi``: the FMI version
    (default FMI 2.0; :func:`build_model_fmu3`)."""
    from . import build

    native_model(name)
    dest = model_fmu_path(name, out_dir, fmi)
    if not force and not is_model_stale(name, dest, all_platforms, fmi):
        return dest
    return build.build_fmu(model=name, dest=dest, platforms="all" if all_platforms else "host", fmi=fmi)


def model_fmu_path3(name: str, out_dir: str | Path | None = None) -> Path:
    """Where :func:`build_model_fmu3` writes the FMI 3.0 FMU of ``name``: ``<out_dir>/<modelIdentifier>-fmi3.fmu``."""
    return model_fmu_path(name, out_dir, FMI3)


def is_model_stale3(name: str, fmu: str | Path | None = None) -> bool:
    """True if the FMI 3.0 FMU of ``name`` is missing or was built from other sources."""
    return is_model_stale(name, fmu, fmi=FMI3)


def build_model_fmu3(name: str, all_platforms: bool = False, out_dir: str | Path | None = None,
                     force: bool = False) -> Path:
    """The FMI 3.0 build of ``name`` (the same model file and framework contract as the FMI 2.0 FMU, through
    fmu/native/fmu_framework3.c; inputs and per-leg or per-axis outputs as arrays), reused when up to date."""
    return build_model_fmu(name, all_platforms, out_dir, force, FMI3)


def pose_source_with_trajectory(csv_path: str | Path, dest: str | Path, spline: str = "not-a-knot",
                                angles: str = "rad", all_platforms: bool = False,
                                fmu: str | Path | None = None) -> Path:
    """A copy of the pose-source FMU at ``dest`` whose ``resources/trajectory.csv`` is the table of the runner's
    CSV trajectory ``csv_path`` (:func:`fmu.pose_source_interface.trajectory_table`; ``spline`` and ``angles``
    as the runner's csv options); set its parameter ``trajectory = 2`` to play it.  The binaries and GUID are
    the built FMU's (``fmu``, default :func:`build_model_fmu`'s): the table is data.  Returns ``dest``."""
    import zipfile

    from . import build
    from .pose_source_interface import TABLE_FILE, trajectory_table

    table = trajectory_table(csv_path, spline, angles)
    source = build_model_fmu("pose_source", all_platforms=all_platforms) if fmu is None else Path(fmu)
    with zipfile.ZipFile(source) as zf:
        entries = {name: zf.read(name) for name in zf.namelist()}
    entries[f"resources/{TABLE_FILE}"] = table.encode()
    dest = Path(dest)
    build._write_reproducible(entries, dest)
    return dest
