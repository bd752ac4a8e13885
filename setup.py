"""Build of the compiled kernel and of pbwire's packing module (the rest of the project metadata is
in pyproject.toml).  ``pipelines._pbpack`` (pipelines/_pbpack.c) writes the MCAP messages of a batch
into their bytes objects; the flags below apply to it too.

The C99 kernel (stewart_core/kernel/stewart_kernel.c, sk_params.c) is compiled together with its
CPython binding (_kernelmodule.c) into the extension module ``stewart_core.kernel._kernel`` by
``python -m pip install -e .`` (or a wheel build).  gcc and clang get -ffp-contract=off so no
multiply-add is fused (deterministic results, equal across builds of the same code), and -O2
instead of Python's -O3: the same code generation as the C timing loop of
benchmarks/bench_core.py (gcc's -O3 vectorizer makes this kernel about 30 % slower).
"""

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

KERNEL = "stewart_core/kernel"


class BuildKernel(build_ext):
    def build_extensions(self):
        if self.compiler.compiler_type in ("unix", "mingw32", "cygwin"):
            for ext in self.extensions:
                ext.extra_compile_args += ["-O2", "-ffp-contract=off", "-fno-fast-math", "-fvisibility=hidden"]
        super().build_extensions()


setup(
    ext_modules=[
        Extension(
            "stewart_core.kernel._kernel",
            sources=[f"{KERNEL}/_kernelmodule.c", f"{KERNEL}/stewart_kernel.c", f"{KERNEL}/sk_params.c",
                     f"{KERNEL}/sk_jacobian.c", f"{KERNEL}/sk_forward.c"],
            depends=[f"{KERNEL}/stewart_kernel.h", f"{KERNEL}/sk_param_layout.h", f"{KERNEL}/sk_result_layout.h",
                     f"{KERNEL}/sk_internal.h"],
            include_dirs=[KERNEL],
        ),
        # the log writers' message packing (pipelines/pbwire.py)
        Extension("pipelines._pbpack", sources=["pipelines/_pbpack.c"]),
    ],
    cmdclass={"build_ext": BuildKernel},
)
