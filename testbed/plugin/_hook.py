"""Start-up hook: register the gradfield plugin as soon as ``mujoco`` is imported.

Installed (by setup.py) as the top-level module ``_gradnav_mujoco_hook`` with a
one-line ``.pth`` file, so it runs in every interpreter; it therefore imports nothing
heavy, not even ``testbed``, and does nothing until ``mujoco`` itself is imported. A version
mismatch becomes a warning here (``import mujoco`` must keep working) and an error
from :func:`testbed.plugin.load`.
"""

import importlib.abc
import importlib.machinery
import sys


class _AfterMujoco(importlib.abc.MetaPathFinder):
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
                from testbed import plugin

                plugin.load()
            except Exception as exc:  # never break `import mujoco` itself
                import warnings

                warnings.warn(f"gradnav: {exc}", RuntimeWarning, stacklevel=2)

        spec.loader.exec_module = exec_then_register
        return spec


if "mujoco" not in sys.modules:
    sys.meta_path.insert(0, _AfterMujoco())
