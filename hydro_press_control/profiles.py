"""Setpoint profiles: an initial pressure followed by steps and ramps, defined in YAML.

A profile file::

    name: press_cycle
    description: steps and ramps
    initial: 1.0e6          # Pa
    duration: 6.0           # s
    segments:
      - {at: 0.5, to: 4.0e6}             # a step at t = 0.5 s to 40 bar
      - {at: 2.0, to: 1.2e7, ramp: 1.0}  # a ramp from t = 2 s to 120 bar, lasting 1 s

The built-in profiles (``mild``, ``violent``, ...) are the files in ``config/profiles/``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hydro_press_control.parameters import ParameterError, config_dir
from hydro_press_control.ros_yaml import read_yaml

#: Highest pressure a profile may ask for [Pa] (the governor clamps to its own range too).
MAX_PROFILE_PRESSURE = 1e8


class ProfileError(ParameterError):
    """A profile is malformed; the message names the field."""


@dataclass(frozen=True)
class Segment:
    """From time ``at`` [s], move the setpoint to ``to`` [Pa], as a step or a ``ramp`` [s] long."""

    at: float
    to: float
    ramp: float = 0.0


@dataclass(frozen=True)
class SetpointProfile:
    """A piecewise-linear setpoint x_d(t) [Pa] over ``[0, duration]`` [s]."""

    name: str
    initial: float
    duration: float
    segments: tuple[Segment, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        where = f"profile '{self.name}'"
        for label, value in (("initial", self.initial), ("duration", self.duration)):
            if not math.isfinite(value):
                raise ProfileError(f"{where}: {label} = {value!r} must be finite")
        if not 0.0 <= self.initial <= MAX_PROFILE_PRESSURE:
            raise ProfileError(
                f"{where}: initial = {self.initial!r} Pa is outside [0, {MAX_PROFILE_PRESSURE:g}]"
            )
        if self.duration <= 0.0:
            raise ProfileError(f"{where}: duration = {self.duration!r} s must be positive")
        end = 0.0
        for i, seg in enumerate(self.segments):
            label = f"{where}: segments[{i}]"
            if not all(math.isfinite(v) for v in (seg.at, seg.to, seg.ramp)):
                raise ProfileError(f"{label} has a non-finite value: {seg}")
            if not 0.0 <= seg.to <= MAX_PROFILE_PRESSURE:
                raise ProfileError(
                    f"{label}.to = {seg.to!r} Pa is outside [0, {MAX_PROFILE_PRESSURE:g}]"
                )
            if seg.ramp < 0.0:
                raise ProfileError(f"{label}.ramp = {seg.ramp!r} s must not be negative")
            if seg.at < end:
                raise ProfileError(
                    f"{label}.at = {seg.at!r} s starts before the previous segment ends ({end!r} s)"
                )
            end = seg.at + seg.ramp

    def values(self, t: np.ndarray) -> np.ndarray:
        """x_d at the times ``t`` [s] (vectorised)."""
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape, self.initial)
        level = self.initial
        for seg in self.segments:
            if seg.ramp > 0.0:
                frac = np.clip((t - seg.at) / seg.ramp, 0.0, 1.0)
                out = np.where(t >= seg.at, level + frac * (seg.to - level), out)
            else:
                out = np.where(t >= seg.at, seg.to, out)
            level = seg.to
        return out

    def value(self, t: float) -> float:
        """x_d(t) [Pa]."""
        return float(self.values(np.asarray([t]))[0])

    def to_dict(self) -> dict[str, Any]:
        """The profile in its YAML form."""
        return {
            "name": self.name,
            "description": self.description,
            "initial": self.initial,
            "duration": self.duration,
            "segments": [
                {"at": s.at, "to": s.to, **({"ramp": s.ramp} if s.ramp else {})}
                for s in self.segments
            ],
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], default_name: str = "profile") -> SetpointProfile:
        """Build and validate a profile from its YAML form."""
        if not isinstance(data, Mapping):
            raise ProfileError(
                f"profile '{default_name}' must be a mapping with initial, duration and segments"
            )
        known = {"name", "description", "initial", "duration", "segments"}
        unknown = sorted(set(map(str, data)) - known)
        name = str(data.get("name", default_name))
        if unknown:
            raise ProfileError(
                f"profile '{name}': unknown key(s) {', '.join(unknown)} "
                f"(known: {', '.join(sorted(known))})"
            )
        for key in ("initial", "duration"):
            if key not in data:
                raise ProfileError(f"profile '{name}': missing key '{key}'")
        segments = []
        raw_segments = data.get("segments") or []
        if not isinstance(raw_segments, list):
            raise ProfileError(f"profile '{name}': segments must be a list")
        for i, raw in enumerate(raw_segments):
            if not isinstance(raw, Mapping) or "at" not in raw or "to" not in raw:
                raise ProfileError(f"profile '{name}': segments[{i}] needs 'at' [s] and 'to' [Pa]")
            extra = sorted(set(map(str, raw)) - {"at", "to", "ramp"})
            if extra:
                raise ProfileError(
                    f"profile '{name}': segments[{i}] has unknown key(s) "
                    f"{', '.join(extra)} (known: at, to, ramp)"
                )
            segments.append(
                Segment(
                    at=_number(raw["at"], name, f"segments[{i}].at"),
                    to=_number(raw["to"], name, f"segments[{i}].to"),
                    ramp=_number(raw.get("ramp", 0.0), name, f"segments[{i}].ramp"),
                )
            )
        return cls(
            name=name,
            initial=_number(data["initial"], name, "initial"),
            duration=_number(data["duration"], name, "duration"),
            segments=tuple(segments),
            description=str(data.get("description", "")),
        )

    @classmethod
    def from_file(cls, path: str | os.PathLike[str]) -> SetpointProfile:
        """Load a profile YAML file."""
        try:
            return cls.from_dict(read_yaml(path), default_name=Path(path).stem)
        except ProfileError as err:
            raise ProfileError(f"{path}: {err}") from err


def _number(value: Any, name: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ProfileError(f"profile '{name}': {key} = {value!r} must be a number")
    return float(value)


def builtin_profiles() -> list[str]:
    """Names of the profiles shipped in ``config/profiles/``."""
    return sorted(p.stem for p in (config_dir() / "profiles").glob("*.yaml"))


def load_profile(name_or_path: str) -> SetpointProfile:
    """A built-in profile by name (``mild``, ``violent``, ...) or a profile file by path."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return SetpointProfile.from_file(path)
    builtin = config_dir() / "profiles" / f"{name_or_path}.yaml"
    if not builtin.is_file():
        raise ProfileError(
            f"unknown profile '{name_or_path}' (built-in: "
            f"{', '.join(builtin_profiles())}; or give a YAML file)"
        )
    return SetpointProfile.from_file(builtin)
