"""Build the gradfield MuJoCo sensor plugin against the exact MuJoCo of the build.

The plugin is a plain shared library (not a Python extension): it is compiled with the
headers of the ``mujoco-core`` wheel in the build environment (since MuJoCo 4 the
``mujoco`` wheel is pure Python; ``mujoco-core`` holds ``mujoco/include/`` and
``mujoco/libmujoco.so.<version>``) and linked to that library. The version it was built
for is written beside it (``testbed/plugin/_build.py``) so a mismatch at run time is a
clear error, not a dlopen failure. ``import mujoco`` registers it through the
``mujoco.plugins`` entry point declared in pyproject.toml (no start-up hook).
"""

import os
import re
import subprocess
import sys
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path, PurePosixPath

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).parent
SOURCE = HERE / "testbed" / "plugin" / "gradfield.c"
CORE = "mujoco-core"


def _mujoco() -> tuple[str, Path, Path, PurePosixPath]:
    """MuJoCo of the build environment, from its wheel's file list (nothing imported).

    Returns the version, the include directory, the library and the library's path
    relative to its site-packages (for the run-time rpath).
    """
    try:
        dist = distribution(CORE)
    except PackageNotFoundError:
        sys.exit(f"setup.py: {CORE} is not installed in the build environment")
    ver = dist.version
    files = {PurePosixPath(str(f)): f for f in dist.files or ()}
    lib = next((p for p in files if p.name == f"libmujoco.so.{ver}"), None)
    header = next((p for p in files if p.parts[-2:] == ("mujoco", "mujoco.h")), None)
    if lib is None or header is None:
        sys.exit(f"setup.py: {CORE} {ver} has no libmujoco.so.{ver} or mujoco/mujoco.h")
    include = Path(dist.locate_file(files[header])).parents[1]
    # The header's own version must be the library's: mjVERSION_HEADER is e.g. 4001000.
    got = re.search(r"#define mjVERSION_HEADER (\d+)", (include / "mujoco/mujoco.h").read_text())
    major, minor, patch = (int(x) for x in ver.split(".")[:3])
    if got is None or int(got[1]) != major * 1_000_000 + minor * 1000 + patch:
        sys.exit(f"setup.py: {include}/mujoco/mujoco.h is not the header of MuJoCo {ver}")
    return ver, include, Path(dist.locate_file(files[lib])), lib


def build_plugin(out_dir: Path) -> None:
    """Compile ``gradfield.c`` into ``out_dir/libgradfield.so``."""
    ver, include, lib, lib_rel = _mujoco()
    out_dir.mkdir(parents=True, exist_ok=True)
    cc = os.environ.get("CC", "cc")
    # Installed layout: site-packages/testbed/plugin/ -> site-packages/<dir of libmujoco>.
    # `import mujoco` has loaded that library by its soname before the plugin, so the
    # rpath matters only to tools (ldd) and to loading the plugin outside Python. No
    # absolute rpath: the build environment is a temporary directory.
    rpath_rel = f"$ORIGIN/../../{lib_rel.parent}"
    cmd = [
        cc, "-O2", "-std=c11", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
        f"-DGRADFIELD_MUJOCO_VERSION=\"{ver}\"",
        f"-I{include}", str(SOURCE),
        f"-L{lib.parent}", f"-l:{lib.name}",
        f"-Wl,-rpath,{rpath_rel}",
        "-lm", "-o", str(out_dir / "libgradfield.so"),
    ]
    subprocess.run(cmd, check=True)
    (out_dir / "_build.py").write_text(
        '"""Written by setup.py: the MuJoCo the plugin was compiled against."""\n\n'
        f'MUJOCO_VERSION = "{ver}"\n'
    )


class BuildPyWithPlugin(build_py):
    """``build_py`` that also compiles the plugin."""

    def run(self):
        """Build the Python files, then the plugin."""
        super().run()
        build_plugin(Path(self.build_lib) / "testbed" / "plugin")


if __name__ == "__main__":
    setup(cmdclass={"build_py": BuildPyWithPlugin})
