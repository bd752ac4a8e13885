"""What differs between the FMI 2.0 and the FMI 3.0 build of a native FMU: one row per version.

Everything else is one build path that takes a row (:mod:`fmu.native_build` stages and compiles the
sources, :mod:`fmu.build` writes the archive and checks staleness): the same model files, kernel,
shared framework code, flags, toolchains, reproducible archive and source-hash token for both.

* FMI 2.0 (:data:`FMI2`, ``python -m fmu.build``): ``fmu_framework.c``, ``<modelIdentifier>.fmu``,
  binaries in linux64 / win64 / darwin64 (one universal dylib for both Mac CPUs), the token is the
  ``guid`` attribute.
* FMI 3.0 (:data:`FMI3`, ``python -m fmu.build3`` or ``--fmi3``): ``fmu_framework3.c`` with the
  generated array table ``sp_arrays.h``, ``<modelIdentifier>-fmi3.fmu``, binaries in FMI 3.0's
  platform tuples (one image each: FMI 3.0 names the Apple-silicon binary), the token is the
  ``instantiationToken``, ``sources/buildDescription.xml`` for a source build.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

from . import documentation, model_description, model_description3
from .fmi3_interface import c_header3

#: (zig target of each image -- several: one Mach-O universal binary --, library suffix)
Targets = tuple[tuple[str, ...], str]


@dataclass(frozen=True, eq=False)   # eq=False: hashed by identity, a key of the build's caches
class FmiVersion:
    """One FMI version's facts.  ``headers``: staged flat into sources/ besides the common ones
    (:data:`fmu.native_build.COMMON_HEADERS`); ``zig_targets``: the platform folder under
    ``binaries/`` of every platform of an ``all`` build, in build order; ``host_platforms``:
    ``sys.platform`` -> the folder of a ``host`` build; ``digest_tag``: in the digests of the
    build's inputs, so that the two versions' tokens differ; ``generated_headers(iface, source)``:
    the version's generated headers besides sp_variables.h (iface None: the inverse FMU's table);
    ``extra_sources(c_files, model_identifier)``: further files of sources/; ``schemas``: (zip
    entry, its validator returning the problems); ``documentation(kind)``: documentation/index.html
    of the inverse and do-nothing FMUs."""

    name: str                   # "FMI 2.0": in messages
    framework: str              # fmu/native/ file of the FMI framework (with native_build.SHARED_SOURCES)
    headers: tuple[str, ...]
    zig_targets: dict[str, Targets]
    host_platforms: dict[str, str]
    cross_compiled: str         # which binaries need zig (its error message)
    compile_label: str          # "compiling the <label> for <platform> failed"
    fmu_suffix: str             # the FMU file: <modelIdentifier><fmu_suffix>.fmu
    token_name: str             # what the standard calls the build's token
    token_attribute: str        # its attribute of <fmiModelDescription>
    digest_tag: str
    generation_tool: str        # generationTool, before the toolchains' identities
    log_categories: tuple[tuple[str, str], ...]
    generate: Callable[..., bytes]          # (token, generation time, BuildFacts, iface) -> modelDescription.xml
    generated_headers: Callable[..., dict[str, str]]
    extra_sources: Callable[[tuple[str, ...], str], dict[str, bytes]]
    schemas: tuple[tuple[str, Callable[[bytes], list[str]]], ...]
    documentation: Callable[[str], bytes]


FMI2 = FmiVersion(
    name="FMI 2.0", framework="fmu_framework.c",
    headers=("fmi2/fmi2Functions.h", "fmi2/fmi2FunctionTypes.h", "fmi2/fmi2TypesPlatform.h"),
    # darwin64 is one universal dylib: FMI 2.0 has one folder for both Mac CPUs, and a host on Apple
    # silicon loads it into an arm64 process.  macOS 11.0 is the first release on arm64; zig's linker
    # signs the arm64 image ad hoc (LC_CODE_SIGNATURE, also with -s), without which Apple silicon
    # refuses to map its code
    zig_targets={"linux64": (("x86_64-linux-gnu.2.17",), ".so"), "win64": (("x86_64-windows-gnu",), ".dll"),
                 "darwin64": (("x86_64-macos.11.0", "aarch64-macos.11.0"), ".dylib")},
    host_platforms={"linux": "linux64", "darwin": "darwin64", "win32": "win64"},
    cross_compiled="the win64 and darwin64 binaries", compile_label="native FMU",
    fmu_suffix="", token_name="GUID", token_attribute="guid", digest_tag="",
    generation_tool="stewart-fmu native C", log_categories=model_description.LOG_CATEGORIES,
    generate=model_description.generate,
    generated_headers=lambda iface, source: {},
    extra_sources=lambda c_files, model_identifier: {},
    schemas=(("modelDescription.xml", model_description.schema_problems),),
    documentation=documentation.index_html,
)

FMI3 = FmiVersion(
    name="FMI 3.0", framework="fmu_framework3.c",
    headers=("sp_arrays.h", "fmi3/fmi3Functions.h", "fmi3/fmi3FunctionTypes.h", "fmi3/fmi3PlatformTypes.h"),
    zig_targets={"x86_64-linux": (("x86_64-linux-gnu.2.17",), ".so"),
                 "aarch64-linux": (("aarch64-linux-gnu.2.17",), ".so"),
                 "x86_64-windows": (("x86_64-windows-gnu",), ".dll"),
                 "x86_64-darwin": (("x86_64-macos.11.0",), ".dylib"),
                 "aarch64-darwin": (("aarch64-macos.11.0",), ".dylib")},
    host_platforms={"linux": "x86_64-linux"},
    cross_compiled="the FMI 3.0 binaries for other platforms", compile_label="FMI 3.0 FMU",
    fmu_suffix="-fmi3", token_name="instantiationToken", token_attribute="instantiationToken",
    digest_tag="fmi3 ", generation_tool="stewart-fmu native C, FMI 3.0",
    log_categories=model_description3.LOG_CATEGORIES3,
    generate=model_description3.generate3,
    generated_headers=lambda iface, source: {"sp_arrays.h": c_header3(iface, source)},
    extra_sources=lambda c_files, model_identifier: {
        "buildDescription.xml": model_description3.build_description(c_files, model_identifier)},
    schemas=(("modelDescription.xml", functools.partial(model_description3.schema_problems3,
                                                        schema="fmi3ModelDescription.xsd")),
             ("sources/buildDescription.xml", functools.partial(model_description3.schema_problems3,
                                                                schema="fmi3BuildDescription.xsd"))),
    documentation=lambda kind: documentation.index_html3(),
)

VERSIONS = (FMI2, FMI3)
