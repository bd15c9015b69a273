"""``with`` for the bag's files: a class with ``close()`` is its own context manager."""

from __future__ import annotations

from abc import ABC, abstractmethod
from types import TracebackType
from typing import Self


class Closing(ABC):
    """``with x:`` gives ``x`` and calls ``x.close()`` at the end, also after an exception."""

    @abstractmethod
    def close(self) -> None:
        """Release the files (idempotent)."""

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self.close()
