"""Errors of the rosbag2 tools.

Every error names the bag and what is wrong with it, so that a command-line user can act on the
message alone.  All derive from :class:`BagError`.
"""

from __future__ import annotations


class BagError(Exception):
    """A rosbag2 recording cannot be written, read or analysed."""


class BagNotFoundError(BagError, FileNotFoundError):
    """The path names no bag (neither a bag directory nor a storage file)."""


class BagExistsError(BagError, FileExistsError):
    """The output path of a new bag exists already; bags are never overwritten."""


class CorruptBagError(BagError):
    """The bag's metadata or a storage file is unreadable: truncated, corrupt or unclosed."""


class MissingTopicError(BagError):
    """Topics that the analysis needs are not in the bag (or have no messages).

    Attributes
    ----------
    missing : tuple of str
        The missing topics (contract names, relative).
    present : tuple of str
        The topics that the bag does contain.
    """

    def __init__(self, message: str, missing: tuple[str, ...], present: tuple[str, ...]) -> None:
        super().__init__(message)
        self.missing = missing
        self.present = present


class TopicTypeError(BagError):
    """A topic has a message type other than the contract's, or messages of the wrong layout."""


class UnknownMessageTypeError(BagError):
    """A message type is neither in the ROS 2 Jazzy type store nor defined in the bag."""
