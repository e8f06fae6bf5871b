"""The native kernels: one C extension, ``sandreg._lib``, built from ``src/csrc/*.c`` (C99,
a C compiler is needed to build from source).  Everything else is in ``pyproject.toml``."""

from __future__ import annotations

import glob
import sys

from setuptools import Extension, setup

flags = [] if sys.platform == "win32" else ["-O2", "-std=c99", "-fvisibility=hidden", "-ffp-contract=off"]
setup(
    ext_modules=[
        Extension(
            "sandreg._lib",
            sources=sorted(glob.glob("src/csrc/*.c")),
            depends=sorted(glob.glob("src/csrc/*.h")),
            include_dirs=["src/csrc"],
            extra_compile_args=flags,
            libraries=[] if sys.platform == "win32" else ["m"],
        )
    ]
)
