"""Errors shared by the core's parameter handling and the ROS parameter file module."""

from __future__ import annotations


class ParameterError(ValueError):
    """A parameter value, set or file is invalid; the message names the key and what is allowed."""
