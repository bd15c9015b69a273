"""rosbag2 writing and reading through ``rosbags`` (no rclpy).

* :mod:`~hydro_press_control.bag.writer`: :class:`BagWriter`, serialised messages into a new bag.
* :mod:`~hydro_press_control.bag.reader`: :class:`BagReader`, topics and messages of any bag.
* :mod:`~hydro_press_control.bag.run_writer`: :func:`write_run_bag`, a RunSeries as the nodes'
  recording.
* :mod:`~hydro_press_control.bag.run_reader`: :func:`read_run`, a recording as a RunSeries.
* :mod:`~hydro_press_control.bag.cdr`, :mod:`~hydro_press_control.bag.typestore`: messages.
* :mod:`~hydro_press_control.bag.provenance`: recorded parameters, limits, governor mode.
* :mod:`~hydro_press_control.bag.recorder_process`: ``bag_recorder`` as a child process.
* :mod:`~hydro_press_control.bag.errors`: :class:`BagError` and its kinds.
"""

from hydro_press_control.bag.errors import (
    BagError,
    BagExistsError,
    BagNotFoundError,
    CorruptBagError,
    MissingTopicError,
    TopicTypeError,
    UnknownMessageTypeError,
)
from hydro_press_control.bag.reader import BagReader
from hydro_press_control.bag.run_reader import read_run
from hydro_press_control.bag.run_writer import write_run_bag
from hydro_press_control.bag.writer import BagWriter

__all__ = [
    "BagError",
    "BagExistsError",
    "BagNotFoundError",
    "BagReader",
    "BagWriter",
    "CorruptBagError",
    "MissingTopicError",
    "TopicTypeError",
    "UnknownMessageTypeError",
    "read_run",
    "write_run_bag",
]
