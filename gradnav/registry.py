"""Registries of the extension points, filled from Python entry points.

Every extension point is a named registry whose entries come from an entry-point group,
as python-can finds its interfaces: the built-ins are declared in gradnav's own
``pyproject.toml``, and a user's package adds one by declaring an entry point in the same
group, without editing gradnav::

    [project.entry-points."gradnav.error_models"]
    my_model = "my_package.module:MyModel"

- ``gradnav.methods``: estimation methods (:data:`gradnav.estimation.methods.METHODS`);
- ``gradnav.error_models``: navigator error models
  (:data:`gradnav.model.errormodels.ERROR_MODELS`);
- ``gradnav.frame_profiles``: frame profiles, classic, FD, ...
  (:data:`gradnav.bus.profiles.PROFILES`);
- ``testbed.motions``: motion laws of scenarios (:data:`testbed.world.motions.MOTIONS`).

Entries are imported only when asked for (:meth:`Registry.get`), so a broken or heavy
third-party entry never breaks the others. A name nobody registered is an
:class:`~gradnav.exceptions.UnknownNameError` listing the registered names.
"""

from __future__ import annotations

from collections.abc import Iterator
from importlib.metadata import EntryPoint, entry_points
from typing import Generic, TypeVar

from gradnav.exceptions import InputError, UnknownNameError

T = TypeVar("T")


class Registry(Generic[T]):
    """Named entries of one entry-point group, loaded on first use.

    Parameters
    ----------
    group : str
        The entry-point group, e.g. ``"gradnav.error_models"``.
    kind : str
        What an entry is, for messages (``"error model"``).
    """

    def __init__(self, group: str, kind: str) -> None:
        self.group, self.kind = group, kind
        self._loaded: dict[str, T] = {}
        self._extra: dict[str, T] = {}
        self._points: dict[str, EntryPoint] | None = None

    def _entry_points(self) -> dict[str, EntryPoint]:
        if self._points is None:
            points: dict[str, EntryPoint] = {}
            for ep in entry_points(group=self.group):
                old = points.get(ep.name)
                # The same distribution seen twice on sys.path (an editable install beside a
                # regular one) is one entry; two different targets for one name are not.
                if old is not None and old.value != ep.value:
                    raise InputError(f"{self.kind} {ep.name!r} is registered twice in entry-point "
                                     f"group {self.group}: {old.value} and {ep.value}")
                points[ep.name] = ep
            self._points = points
        return self._points

    def names(self) -> list[str]:
        """The registered names, sorted."""
        return sorted({*self._entry_points(), *self._extra})

    def __contains__(self, name: object) -> bool:
        return name in self._extra or name in self._entry_points()

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def get(self, name: str) -> T:
        """The entry registered as ``name``.

        Raises
        ------
        UnknownNameError
            If no entry has that name (the message lists the registered ones).
        InputError
            If the entry point names something that cannot be imported.
        """
        if name in self._extra:
            return self._extra[name]
        if name in self._loaded:
            return self._loaded[name]
        ep = self._entry_points().get(name) if isinstance(name, str) else None
        if ep is None:
            known = ", ".join(self.names()) or "none (is gradnav installed?)"
            raise UnknownNameError(f"unknown {self.kind} {name!r}: registered are {known}")
        try:
            obj = ep.load()
        except Exception as exc:  # a third party's broken entry: name it, keep the rest
            raise InputError(f"{self.kind} {name!r} ({ep.value}, entry-point group "
                             f"{self.group}) cannot be loaded: {type(exc).__name__}: {exc}"
                             ) from exc
        self._loaded[name] = obj
        return obj

    def register(self, name: str, obj: T) -> None:
        """Register ``obj`` as ``name`` in this process only (tests, notebooks)."""
        self._extra[name] = obj

    def unregister(self, name: str) -> None:
        """Remove an entry added by :meth:`register`."""
        self._extra.pop(name, None)

    def refresh(self) -> None:
        """Forget what was discovered, so that newly installed entry points are seen."""
        self._points = None
        self._loaded.clear()
