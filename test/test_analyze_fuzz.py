"""Damaged, hostile and odd inputs to ``hydro-press-analyze``: a message and a status, never a
traceback or a hang (random damage to storage files, odd metadata.yaml, FIFOs, devices)."""

from __future__ import annotations

import os
import random
import shutil
from pathlib import Path

import pytest
from helpers import small_run

from hydro_press_control.bag import write_run_bag
from hydro_press_control.cli.analyze import main

SEED = 20261216


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("fuzz")
    run = small_run(1500)
    return {st: write_run_bag(run, root / f"base_{st}", storage=st) for st in ("mcap", "sqlite3")}


def _storage(bag: Path) -> Path:
    return next(p for p in bag.iterdir() if p.suffix in (".mcap", ".db3"))


def _damage(bag: Path, i: int) -> None:
    rng = random.Random(SEED + i)
    f = _storage(bag)
    data = bytearray(f.read_bytes())
    kind = i % 3
    if kind == 0:  # a few random bytes
        for _ in range(rng.randint(1, 20)):
            data[rng.randrange(len(data))] = rng.randrange(256)
    elif kind == 1:  # cut short anywhere
        data = data[: rng.randrange(len(data))]
    else:  # a block of noise
        a = rng.randrange(len(data))
        data[a : a + rng.randint(1, 5000)] = rng.randbytes(rng.randint(1, 5000))
    f.write_bytes(bytes(data))


METADATA = {
    "deep list": lambda text: "[" * 5000 + "]" * 5000,
    "deep mapping": lambda text: "a: " + "{b: " * 3000 + "1" + "}" * 3000,
    "zstd file claimed": lambda text: text.replace(
        "compression_format: ''", "compression_format: zstd"
    ).replace("compression_mode: ''", "compression_mode: file"),
    "zstd messages claimed": lambda text: text.replace(
        "compression_format: ''", "compression_format: zstd"
    ).replace("compression_mode: ''", "compression_mode: message"),
    "not UTF-8": lambda text: "\udcff\udcfe garbage",
    "not a mapping": lambda text: "rosbag2_bagfile_information: 5",
    "future version": lambda text: text.replace("version: 9", "version: 99"),
    "empty": lambda text: "",
    "half": lambda text: text[: len(text) // 2],
    "unknown storage": lambda text: text.replace(
        "storage_identifier: mcap", "storage_identifier: rosbag_v2"
    ),
    "integer topic name": lambda text: text.replace("name: /pressure\n", "name: 12\n"),
    "odd durations": lambda text: text.replace("nanoseconds", "nanos"),
}


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
@pytest.mark.parametrize("i", range(15))
def test_damaged_storage_files(bags, tmp_path, capsys, storage, i) -> None:
    bag = shutil.copytree(bags[storage], tmp_path / "bag")
    _damage(bag, i)
    assert main([str(bag)]) in (0, 1)  # 0: read up to the damage, with a note
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err


@pytest.mark.parametrize("name", list(METADATA))
def test_odd_metadata(bags, tmp_path, capsys, name) -> None:
    bag = shutil.copytree(bags["mcap"], tmp_path / "bag")
    meta = bag / "metadata.yaml"
    text = METADATA[name](meta.read_text())
    meta.write_bytes(text.encode("utf-8", "surrogateescape"))
    assert main([str(bag)]) in (0, 1)
    assert "Traceback" not in capsys.readouterr().err


def _fifo_bag(path: Path) -> None:
    os.mkfifo(path)


def _fifo_storage(path: Path) -> None:
    path.mkdir()
    os.mkfifo(path / "x.mcap")


def _fifo_metadata(path: Path, base: Path) -> None:
    shutil.copytree(base, path)
    (path / "metadata.yaml").unlink()
    os.mkfifo(path / "metadata.yaml")


def _fifo_listed_storage(path: Path, base: Path) -> None:
    shutil.copytree(base, path)
    storage = _storage(path)
    storage.unlink()
    os.mkfifo(storage)


def _fake_zstd(path: Path) -> None:
    path.mkdir()
    (path / "x.mcap").write_bytes(b"\x28\xb5\x2f\xfd" + bytes(range(256)))


def _device(path: Path) -> None:
    os.symlink("/dev/zero", path)


@pytest.mark.parametrize(
    "make",
    [_fifo_bag, _fifo_storage, _fifo_metadata, _fifo_listed_storage, _fake_zstd, _device],
    ids=lambda f: f.__name__.strip("_"),
)
def test_special_files_are_refused_without_hanging(bags, tmp_path, capsys, make) -> None:
    target = tmp_path / "bag"
    if make.__code__.co_argcount == 2:
        make(target, bags["mcap"])
    else:
        make(target)
    status = main([str(target)])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    # refused naming the path; a FIFO in place of metadata.yaml: the storage file is read
    assert (status == 1 and str(target) in err) or (status == 0 and make is _fifo_metadata)
