"""Start-up hook: register the gradfield plugin as soon as ``mujoco`` is imported.

Installed (by setup.py) as the top-level module ``_gradnav_mujoco_hook`` with a
one-line ``.pth`` file, so it runs in every interpreter; it therefore imports nothing
heavy, not even ``testbed``, and does nothing until ``mujoco`` itself is imported. It
finds the plugin beside itself (``testbed/plugin/`` of the same site-packages), so it
works whatever ``sys.path`` says later, a source checkout in the working directory
included. A version mismatch becomes a warning here (``import mujoco`` must keep
working) and an error from :func:`testbed.plugin.load`.
"""

import importlib.machinery
import os
import sys

# os.path, not pathlib: this runs at every interpreter start-up.
_PLUGIN_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "testbed", "plugin")
#: Path of the registered plugin library, once registered.
LOADED = None
#: Why it was not registered (one line), if it was not.
ERROR = None


def _register(mujoco) -> None:
    import re

    global LOADED, ERROR
    lib = os.path.join(_PLUGIN_DIR, "libgradfield.so")
    try:
        with open(os.path.join(_PLUGIN_DIR, "_build.py")) as fh:
            built = re.search(r'MUJOCO_VERSION = "([^"]+)"', fh.read())[1]
    except (OSError, TypeError):
        ERROR = f"gradfield plugin is not built ({lib} missing): reinstall gradnav"
        return
    if built != mujoco.__version__:
        ERROR = (f"gradfield plugin was built against MuJoCo {built} but MuJoCo "
                 f"{mujoco.__version__} is running: reinstall gradnav "
                 f"(`pip install --force-reinstall .`) or install mujoco=={built}")
        return
    mujoco.mj_loadPluginLibrary(lib)
    LOADED = lib


class _AfterMujoco:  # a meta-path finder (importlib.abc would cost ~10 ms at start-up)
    def find_spec(self, name, path=None, target=None):
        if name != "mujoco":
            return None
        sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def exec_then_register(module):
            exec_module(module)
            try:
                _register(module)
            except Exception as exc:  # never break `import mujoco` itself
                global ERROR
                ERROR = f"cannot register the gradfield plugin: {exc}"
            if ERROR is not None:
                import warnings

                warnings.warn(f"gradnav: {ERROR}", RuntimeWarning, stacklevel=2)

        spec.loader.exec_module = exec_then_register
        return spec


if "mujoco" not in sys.modules:
    sys.meta_path.insert(0, _AfterMujoco())
