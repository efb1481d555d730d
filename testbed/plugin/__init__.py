"""The ``gradfield`` MuJoCo sensor plugin: build metadata and loading.

``import mujoco`` registers the plugin by itself: MuJoCo 4 calls, at the end of its
``__init__``, every entry point of the group ``mujoco.plugins`` with no arguments
(``entry_point.load()()``), and turns any exception into a ``RuntimeWarning`` so that the
import goes on. gradnav declares :func:`register` there (pyproject.toml). :func:`load`
does the same explicitly, and is what the testbed calls before compiling a model: there a
failure (not built, built for another MuJoCo) is a one-line :class:`PluginError`.

The library is looked for beside this file, then in the installed ``gradnav``
distribution: in a source checkout on ``sys.path`` this module comes from the unbuilt
source tree, while the library it registers is the installed one.
"""

from __future__ import annotations

import ctypes
import re
from importlib.metadata import distributions
from pathlib import Path

from gradnav.exceptions import PluginError

PLUGIN_NAME = "gradnav.gradfield"
LIBRARY = Path(__file__).with_name("libgradfield.so")
_BUILD = "_build.py"  # written by setup.py beside the library: MUJOCO_VERSION = "x.y.z"

#: Path of the registered library, once registered in this process.
_loaded: str | None = None
_handle = None  # the ctypes handle, kept so the library is never unloaded


def _library() -> Path | None:
    """The first built ``libgradfield.so``: beside this file, else the installed one."""
    if LIBRARY.exists():
        return LIBRARY

    rel = Path(*__name__.split("."), LIBRARY.name)
    for dist in distributions(name="gradnav"):
        path = Path(dist.locate_file(rel))
        if path.exists():
            return path
    return None


def _built_for(library: Path) -> str | None:
    # Read, not imported: `testbed.plugin._build` may be the source tree's (absent).
    try:
        text = library.with_name(_BUILD).read_text()
    except OSError:
        return None
    found = re.search(r'MUJOCO_VERSION = "([^"]+)"', text)
    return found[1] if found else None


def built_for() -> str | None:
    """Return the MuJoCo version the plugin was compiled against, or None if unbuilt."""
    library = _library()
    return None if library is None else _built_for(library)


def check_version(running: str) -> Path:
    """Return the library path; raise :class:`PluginError` unless built for ``running``.

    Parameters
    ----------
    running : str
        The version of the MuJoCo in this process (``mujoco.__version__``).
    """
    library = _library()
    built = None if library is None else _built_for(library)
    if library is None or built is None:
        raise PluginError(
            f"gradfield plugin is not built ({LIBRARY} missing and no installed gradnav "
            "has one): reinstall the package with `pip install .` (or `make install`)"
        )
    if built != running:
        raise PluginError(
            f"gradfield plugin ({library}) was built against MuJoCo {built} but MuJoCo "
            f"{running} is running: reinstall gradnav (`pip install --force-reinstall .`) "
            f"or install mujoco=={built} mujoco-core=={built}"
        )
    return library


def register() -> str:
    """Register the plugin with the MuJoCo being imported (entry point ``mujoco.plugins``).

    Called by ``import mujoco`` itself, once the module is complete but before the import
    statement returns; ``mujoco`` is then already in ``sys.modules``. Registers once per
    process; returns the library path.

    Raises
    ------
    PluginError
        If the plugin is missing or was built for a different MuJoCo version (MuJoCo
        turns it into a warning; :func:`load` raises it again).
    """
    global _loaded, _handle
    if _loaded is not None:
        return _loaded

    # circular: `import mujoco` calls register() through the entry point
    import mujoco

    library = check_version(mujoco.__version__)
    try:
        # Loading runs the library's constructor (mjPLUGIN_LIB_INIT), which registers
        # the plugin with the libmujoco already loaded by `import mujoco`, as MuJoCo
        # loads its own bundled plugins; a second dlopen of one path does nothing.
        _handle = ctypes.CDLL(str(library))
    except OSError as exc:
        raise PluginError(f"cannot load the gradfield plugin {library}: {exc}") from None
    _loaded = str(library)
    return _loaded


def load() -> str:
    """Register the plugin with MuJoCo once; return the library path.

    With the package installed, ``import mujoco`` has registered it already (through
    :func:`register`); otherwise, or if that failed, this registers it or raises why not.

    Raises
    ------
    PluginError
        If the plugin is missing or was built for a different MuJoCo version.
    """
    # circular: `import mujoco` calls register() through the entry point
    import mujoco  # noqa: F401  (its import calls register() through the entry point)

    return register()
