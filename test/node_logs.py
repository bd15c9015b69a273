"""What the nodes logged on stderr, for the node tests (imported by them, not a test module)."""

from __future__ import annotations


class Log:
    """What the nodes logged on stderr so far (captured by pytest's ``capfd``)."""

    def __init__(self, capfd) -> None:
        self._capfd = capfd
        self.text = ""

    def has(self, fragment: str) -> bool:
        self.text += self._capfd.readouterr().err
        return fragment in self.text
