"""Registries by name: the shapes (:data:`escort.geometry.base.SHAPES`) and the motions
(:data:`escort.geometry.motion.MOTIONS`) a scenario file names by ``kind``."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar, Protocol, TypeVar

__all__ = ["register"]


class _Kinded(Protocol):
    kind: ClassVar[str]


C = TypeVar("C", bound="type[_Kinded]")


def register(registry: dict[str, Any], name: str) -> Callable[[C], C]:
    """Class decorator: set ``cls.kind = name`` and record ``cls`` in ``registry`` under it."""

    def deco(cls: C) -> C:
        cls.kind = name
        registry[name] = cls
        return cls

    return deco
