"""Build hook: compile the numba kernels into the package while it is built (see
``src/sandreg/_warmup.py``), so that the first run after ``pip install .`` loads them instead
of spending seconds compiling, and build the ahead-of-time extension ``sandreg._aot`` that
small jobs load without numba (``src/sandreg/_aot_build.py``; needs a C compiler).  A failure
here only costs that head start, never the build."""

from __future__ import annotations

import os
import subprocess
import sys

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.dist import Distribution


class PlatformDistribution(Distribution):
    """The wheel holds machine code (the extension, numba's cache), so it is tagged for the
    interpreter and platform that built it, not ``py3-none-any``."""

    def has_ext_modules(self) -> bool:
        return True


class BuildPyWithKernels(build_py):
    def run(self) -> None:
        super().run()
        if os.environ.get("SANDREG_SKIP_WARMUP") == "1":
            return
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
        # the build's own path first (pip's isolated build environment lives on sys.path)
        env["PYTHONPATH"] = os.pathsep.join([os.path.abspath(self.build_lib), *sys.path])
        try:
            subprocess.run(
                [sys.executable, "-m", "sandreg._warmup"], env=env, check=True, timeout=600
            )
        except (OSError, subprocess.SubprocessError) as exc:
            print(f"sandreg: kernels not precompiled ({exc}); they compile on first use")
        # the ahead-of-time extension small jobs load without numba (sandreg._kernels)
        target = os.path.join(os.path.abspath(self.build_lib), "sandreg")
        try:
            subprocess.run(
                [sys.executable, "-m", "sandreg._aot_build", target],
                env=env,
                check=True,
                timeout=900,
            )
        except (OSError, subprocess.SubprocessError) as exc:
            print(f"sandreg: no ahead-of-time kernels ({exc}); numba runs every job")


setup(cmdclass={"build_py": BuildPyWithKernels}, distclass=PlatformDistribution)
