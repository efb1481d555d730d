"""Build the gradfield MuJoCo sensor plugin against the exact MuJoCo wheel of the build.

The plugin is a plain shared library (not a Python extension): it is compiled with the
headers of the ``mujoco`` wheel in the build environment and linked to its
``libmujoco.so.<version>``. The version it was built for is written beside it
(``testbed/plugin/_build.py``) so a mismatch at run time is a clear error, not a
dlopen failure.
"""

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).parent
SOURCE = HERE / "testbed" / "plugin" / "gradfield.c"
HOOK = "gradnav_mujoco_plugin.pth"
# The hook is installed as a top-level module so that importing it at start-up does not
# import (and pin) the `testbed` package before sys.path is final.
HOOK_MODULE = "_gradnav_mujoco_hook"


def _mujoco():
    import mujoco

    root = Path(mujoco.__file__).parent
    lib = f"libmujoco.so.{mujoco.__version__}"
    if not (root / lib).exists():
        sys.exit(f"setup.py: {root / lib} not found: the mujoco wheel has no {lib}")
    return mujoco.__version__, root, lib


def build_plugin(out_dir: Path) -> None:
    """Compile ``gradfield.c`` into ``out_dir/libgradfield.so``."""
    ver, root, lib = _mujoco()
    out_dir.mkdir(parents=True, exist_ok=True)
    cc = os.environ.get("CC", "cc")
    cmd = [
        cc, "-O2", "-std=c11", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
        f"-DGRADFIELD_MUJOCO_VERSION=\"{ver}\"",
        f"-I{root / 'include'}", str(SOURCE),
        f"-L{root}", f"-l:{lib}",
        # Installed layout: site-packages/testbed/plugin/ -> site-packages/mujoco/.
        "-Wl,-rpath,$ORIGIN/../../mujoco", f"-Wl,-rpath,{root}",
        "-lm", "-o", str(out_dir / "libgradfield.so"),
    ]
    subprocess.run(cmd, check=True)
    (out_dir / "_build.py").write_text(
        '"""Written by setup.py: the MuJoCo the plugin was compiled against."""\n\n'
        f'MUJOCO_VERSION = "{ver}"\n'
    )


class BuildPyWithPlugin(build_py):
    """``build_py`` that also compiles the plugin and installs the import hook."""

    def run(self):
        """Build the Python files, then the plugin and the hook."""
        super().run()
        build_plugin(Path(self.build_lib) / "testbed" / "plugin")
        # The .pth line runs at interpreter start-up; the hook it imports is tiny
        # and only acts once `mujoco` itself is imported.
        lib = Path(self.build_lib)
        (lib / f"{HOOK_MODULE}.py").write_text((HERE / "testbed/plugin/_hook.py").read_text())
        (lib / HOOK).write_text(f"import {HOOK_MODULE}\n")

    def get_outputs(self, include_bytecode=1):
        """List the hook files too, so pip records (and uninstalls) them."""
        outs = super().get_outputs(include_bytecode)
        lib = Path(self.build_lib)
        return [*outs, str(lib / HOOK), str(lib / f"{HOOK_MODULE}.py")]


if __name__ == "__main__":
    setup(cmdclass={"build_py": BuildPyWithPlugin})
