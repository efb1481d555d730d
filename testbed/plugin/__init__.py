"""The ``gradfield`` MuJoCo sensor plugin: build metadata and loading.

``import mujoco`` registers the plugin by itself (a ``.pth`` start-up hook installed
with the package, see :mod:`testbed.plugin._hook`); :func:`load` does the same
explicitly and is what the testbed calls before compiling a model.
"""

from __future__ import annotations

from pathlib import Path

from gradnav.exceptions import PluginError

PLUGIN_NAME = "gradnav.gradfield"
LIBRARY = Path(__file__).with_name("libgradfield.so")

_loaded: str | None = None


def built_for() -> str | None:
    """Return the MuJoCo version the plugin was compiled against, or None if unbuilt."""
    try:
        from testbed.plugin._build import MUJOCO_VERSION
    except ImportError:
        return None
    return MUJOCO_VERSION


def check_version(running: str) -> None:
    """Raise :class:`PluginError` unless the plugin was built for MuJoCo ``running``."""
    built = built_for()
    if built is None or not LIBRARY.exists():
        raise PluginError(
            f"gradfield plugin is not built ({LIBRARY} missing): reinstall the package "
            "with `pip install .` (or `make install`)"
        )
    if built != running:
        raise PluginError(
            f"gradfield plugin was built against MuJoCo {built} but MuJoCo {running} is "
            f"running: reinstall gradnav (`pip install --force-reinstall .`) or install "
            f"mujoco=={built}"
        )


def load() -> str:
    """Register the plugin with MuJoCo once; return the library path.

    With the package installed, ``import mujoco`` has registered it already (the
    start-up hook, from the installed ``testbed/plugin/``); this then only reports the
    hook's outcome. Without the hook (a source tree with its own build) it loads
    :data:`LIBRARY` itself.

    Raises
    ------
    PluginError
        If the plugin is missing or was built for a different MuJoCo version.
    """
    global _loaded
    import sys

    import mujoco

    if _loaded is None:
        hook = sys.modules.get("_gradnav_mujoco_hook")
        if hook is not None and hook.LOADED:
            _loaded = hook.LOADED
        elif hook is not None and hook.ERROR and not LIBRARY.exists():
            raise PluginError(hook.ERROR)
        else:
            check_version(mujoco.__version__)
            # dlopen of an already loaded path returns the same handle without running
            # the registration again.
            mujoco.mj_loadPluginLibrary(str(LIBRARY))
            _loaded = str(LIBRARY)
    return _loaded
