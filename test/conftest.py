"""Test-wide set-up: an isolated DDS domain per pytest process, and ROS fixtures.

Everything here that shapes the environment runs when pytest imports this file, before any test
module imports rclpy or numba:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: DDS discovery never leaves the machine.
* ``ROS_DOMAIN_ID``: each pytest process claims a domain of its own by holding an exclusive
  ``fcntl`` lock on ``/tmp/hydro_press_control_domain_<id>.lock`` for its whole lifetime, so that
  parallel runs on one machine (two checkouts, CI beside a developer, xdist workers) never see
  each other's topics.  An explicit ``ROS_DOMAIN_ID`` in the environment is replaced unless
  ``HYDRO_PRESS_KEEP_DOMAIN=1`` says to keep it.
* ``NUMBA_CACHE_DIR``: compiled kernels are cached in a per-user directory across runs (unless
  already set).
* Hypothesis: the profile ``suite`` (hypothesis' own ``ci`` profile: derandomized, no example
  database, no deadline) is loaded in every run, CI or not, so a property test draws the same
  cases each time and a loaded machine cannot time it out; ``pytest --hypothesis-profile=explore``
  draws new cases (random, 1000 per test, failures kept in ``.hypothesis/``), and
  ``--hypothesis-profile=explore --hypothesis-seed=N`` replays one such run.
"""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import IO, TYPE_CHECKING

import pytest
from hypothesis import settings

from hydro_press_control import ros_domain
from hydro_press_control.ros_domain import DomainClaimError

if TYPE_CHECKING:
    from rclpy.context import Context

KEEP_DOMAIN_ENV = "HYDRO_PRESS_KEEP_DOMAIN"
LOCK_DIR = ros_domain.LOCK_DIR
LOCK_PATTERN = ros_domain.LOCK_PATTERN


def claim_domain_id() -> tuple[int, IO[str] | None]:
    """Choose this process's ROS domain id and hold its lock.

    Returns
    -------
    tuple of (int, file or None)
        The domain id and the open lock file, which must stay open (and referenced) for as long
        as the process uses the domain; None when an explicit id was kept.

    Raises
    ------
    DomainClaimError
        If ``HYDRO_PRESS_KEEP_DOMAIN=1`` is set with an invalid ``ROS_DOMAIN_ID``, or if every
        candidate domain is locked by another process.
    """
    if os.environ.get(KEEP_DOMAIN_ENV) == "1" and os.environ.get("ROS_DOMAIN_ID"):
        text = os.environ["ROS_DOMAIN_ID"]
        try:
            kept = int(text)
        except ValueError as err:
            raise DomainClaimError(
                f"ROS_DOMAIN_ID={text!r} (kept because {KEEP_DOMAIN_ENV}=1) is not an integer"
            ) from err
        if not 0 <= kept <= 232:
            raise DomainClaimError(f"ROS_DOMAIN_ID={kept} is outside 0..232")
        return kept, None
    return ros_domain.claim_domain()


os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
DOMAIN_ID, _DOMAIN_LOCK = claim_domain_id()
os.environ["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
os.environ.setdefault(
    "NUMBA_CACHE_DIR",
    str(
        Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
        / "hydro_press_control"
        / "numba"
    ),
)

# pytest's --hypothesis-profile, applied after this file is imported, overrides the load below.
settings.register_profile("suite", settings.get_profile("ci"))
settings.register_profile(
    "explore", settings.get_profile("default"), max_examples=1000, deadline=None
)
settings.load_profile("suite")


def pytest_report_header(config: pytest.Config) -> list[str]:
    """Show the isolation settings in pytest's header."""
    return [
        f"ROS_DOMAIN_ID={DOMAIN_ID} ROS_AUTOMATIC_DISCOVERY_RANGE="
        f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']} NUMBA_CACHE_DIR="
        f"{os.environ['NUMBA_CACHE_DIR']}"
    ]


@pytest.fixture(scope="session")
def ros_domain_id() -> int:
    """The ROS domain id that this pytest process owns."""
    return DOMAIN_ID


@pytest.fixture
def ros_context(ros_domain_id: int) -> Iterator[Context]:
    """A fresh, initialised rclpy context for one test, shut down afterwards.

    Create nodes with ``context=ros_context`` and executors with ``context=ros_context``; destroy
    the nodes before the test ends.  No signal handlers are installed (rclpy's default for a
    non-default context), so Ctrl-C still stops pytest.
    """
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        context.try_shutdown()


# ---------------------------------------------------------------- launch (where installed)

EXECUTABLES = (
    "press_plant",
    "pressure_controller",
    "reference_governor",
    "pressure_profile",
    "bag_recorder",
)


@pytest.fixture
def ament_prefix(tmp_path, monkeypatch) -> Path:
    prefix = tmp_path / "prefix"
    index = prefix / "share" / "ament_index" / "resource_index" / "packages"
    index.mkdir(parents=True)
    (index / "hydro_press_control").touch()
    share = prefix / "share" / "hydro_press_control"
    share.mkdir()
    (share / "config").symlink_to(Path(__file__).resolve().parents[1] / "config")
    lib = prefix / "lib" / "hydro_press_control"
    lib.mkdir(parents=True)
    bindir = Path(sys.executable).parent
    for name in EXECUTABLES:
        script = bindir / name
        if not script.exists():
            found = shutil.which(name)
            if found is None:
                pytest.skip(f"executable {name} not installed")
            script = Path(found)
        (lib / name).symlink_to(script)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    return prefix
