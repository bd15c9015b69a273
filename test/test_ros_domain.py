"""The domain lock files cannot be turned against another file."""

from __future__ import annotations

import os

from hydro_press_control import ros_domain


def test_a_symlink_in_place_of_the_lock_is_not_followed(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(ros_domain, "LOCK_DIR", tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    os.symlink(victim, ros_domain.lock_path(7))
    assert ros_domain.try_lock(7) is None  # counts as taken
    assert victim.read_text() == "precious\n"
    os.symlink(tmp_path / "nowhere", ros_domain.lock_path(8))  # dangling: not created either
    assert ros_domain.try_lock(8) is None
    assert not (tmp_path / "nowhere").exists()


def test_a_fifo_or_directory_in_place_of_the_lock_is_skipped(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(ros_domain, "LOCK_DIR", tmp_path)
    os.mkfifo(ros_domain.lock_path(5))
    ros_domain.lock_path(6).mkdir()
    assert ros_domain.try_lock(5) is None
    assert ros_domain.try_lock(6) is None


def test_a_hard_link_is_locked_but_not_truncated(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(ros_domain, "LOCK_DIR", tmp_path)
    victim = tmp_path / "victim.txt"
    victim.write_text("precious\n")
    os.link(victim, ros_domain.lock_path(4))
    handle = ros_domain.try_lock(4)
    try:
        assert handle is not None
        assert victim.read_text() == "precious\n"
    finally:
        if handle is not None:
            handle.close()


def test_a_free_domain_is_locked_and_holds_the_pid(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(ros_domain, "LOCK_DIR", tmp_path)
    handle = ros_domain.try_lock(3)
    try:
        assert handle is not None
        assert ros_domain.lock_path(3).read_text() == f"{os.getpid()}\n"
        assert ros_domain.try_lock(3) is None  # flock: a second open file is refused
    finally:
        if handle is not None:
            handle.close()
