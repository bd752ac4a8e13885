"""The system tools some tests need (not Python packages: those come from the install), found one
way and missed one way.

``require("valgrind")`` returns the tool (its path, or the compiler's command) or skips the test
with one reason: ``needs <what> (Debian: <package>)``.  Under ``CI=true`` a missing tool that
.ci/run installs fails the test instead, so CI cannot go green without it.  The optional second
readers (LLVM, rcodesign) are not installed by .ci/run: they only ever skip, with the same reason.
"""

from __future__ import annotations

import glob
import os
import shlex
import shutil
from typing import NamedTuple

import pytest


class Tool(NamedTuple):
    what: str           # what the test needs, in words
    install: str        # how to get it
    ci_installs: bool   # .ci/run installs it: under CI=true its absence fails the run


TOOLS: dict[str, Tool] = {
    "cc": Tool("a C compiler (cc, gcc or $CC)", "Debian: apt-get install gcc libc6-dev", True),
    "valgrind": Tool("valgrind", "Debian: apt-get install valgrind", True),
    "wine": Tool("wine with 64-bit support", "Debian: apt-get install wine wine64", True),
    "lavapipe": Tool("Mesa's CPU Vulkan driver (lavapipe)", "Debian: apt-get install mesa-vulkan-drivers", True),
    "llvm": Tool("llvm-objdump and llvm-nm", "Debian: apt-get install llvm", False),
    "rcodesign": Tool("rcodesign", "cargo install apple-codesign", False),
}

#: where the Vulkan loader finds installed drivers' manifests (lavapipe's is lvp_icd.*.json)
_VULKAN_ICD_DIRS = ("/usr/share/vulkan/icd.d", "/etc/vulkan/icd.d", "/usr/local/share/vulkan/icd.d")


def find(name: str) -> list[str] | None:
    """The command that runs tool ``name`` (for lavapipe: its manifest), None if there is none."""
    if name == "cc":
        if os.environ.get("CC"):
            return shlex.split(os.environ["CC"])
        exe = shutil.which("cc") or shutil.which("gcc")
        return [exe] if exe else None
    if name == "lavapipe":
        found = [m for d in _VULKAN_ICD_DIRS for m in sorted(glob.glob(os.path.join(d, "lvp_icd*.json")))]
        return found[:1] or None
    if name == "llvm":
        exes = [shutil.which("llvm-objdump"), shutil.which("llvm-nm")]
        return exes if all(exes) else None
    exe = shutil.which(name)
    return [exe] if exe else None


def missing_reason(name: str) -> str:
    tool = TOOLS[name]
    return f"needs {tool.what} ({tool.install})"


def on_ci() -> bool:
    return os.environ.get("CI", "").lower() == "true"


def require(name: str) -> list[str]:
    """The command of tool ``name``; else skip the test, or fail it on CI if .ci/run installs the tool."""
    found = find(name)
    if found is None:
        if on_ci() and TOOLS[name].ci_installs:
            pytest.fail(f"CI=true: {missing_reason(name)}; .ci/run installs it")
        pytest.skip(missing_reason(name))
    return found
