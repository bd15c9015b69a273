"""Build script of the ``hydro_press_control`` ROS 2 (ament_python) package.

The same file serves ``colcon build`` (executables go to ``lib/hydro_press_control`` through
``setup.cfg`` so that ``ros2 run`` finds them) and ``pip install`` (console scripts on ``bin/``).
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE_NAME = "hydro_press_control"
VERSION = "0.1.0"  # keep equal to <version> in package.xml (test/test_packaging.py checks it)

#: ROS 2 Jazzy from the PyPI wheels, for machines without a ROS installation.
ROS_WHEELS = [
    "ros-jazzy-rclpy[fastrtps]",
    "ros-jazzy-std-msgs",
    "ros-jazzy-sensor-msgs",
    "ros-jazzy-rosgraph-msgs",
    "ros-jazzy-diagnostic-msgs",
    "ros-jazzy-std-srvs",
]

#: hydro-press-study: Dask for the runs, pyarrow for the run table, tqdm for the progress bar
#: (its statistics use scipy, a core dependency); hydro-press-tune: Optuna for the search.  The
#: core works without them.
STUDY = ["dask[distributed]", "pyarrow", "tqdm", "optuna"]

#: hydro-press-foxglove: the live view's WebSocket server (the Foxglove SDK);
#: hydro-press-live-view: a WebSocket client of it that draws the layout (websockets).
LIVE = ["foxglove-sdk", "websockets"]

setup(
    name=PACKAGE_NAME,
    version=VERSION,
    description=(
        "Load pressure control of a pump/valve driven hydraulic press: simulated plant, "
        "disturbance observer controller with mid-range allocator and smooth reference governor"
    ),
    license="Apache-2.0",
    python_requires=">=3.11",
    packages=find_packages(include=[PACKAGE_NAME, f"{PACKAGE_NAME}.*"]),
    # PEP 561: the package's annotations are its types for the programs that import it.
    package_data={PACKAGE_NAME: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE_NAME}"]),
        (f"share/{PACKAGE_NAME}", ["package.xml"]),
        (f"share/{PACKAGE_NAME}/config", sorted(glob("config/*.yaml"))),
        (f"share/{PACKAGE_NAME}/config/profiles", sorted(glob("config/profiles/*.yaml"))),
        (f"share/{PACKAGE_NAME}/config/studies", sorted(glob("config/studies/*.yaml"))),
        (
            f"share/{PACKAGE_NAME}/config/studies/profiles",
            sorted(glob("config/studies/profiles/*.yaml")),
        ),
        (f"share/{PACKAGE_NAME}/config/foxglove", sorted(glob("config/foxglove/*.json"))),
        (f"share/{PACKAGE_NAME}/config/plotjuggler", sorted(glob("config/plotjuggler/*.xml"))),
        (f"share/{PACKAGE_NAME}/launch", sorted(glob("launch/*.launch.py"))),
    ],
    # rclpy and the message packages are not listed here: a ROS installation provides them, and
    # on a machine without ROS the `ros` extra brings the PyPI wheels.
    install_requires=["numpy", "pyyaml", "numba", "rosbags", "matplotlib", "scipy"],
    # ruff and mypy are pinned to a minor release: a new release's rules must not fail an
    # unchanged tree.
    extras_require={
        "ros": ROS_WHEELS,
        "test": [
            "pytest",
            "ruff~=0.17.7",
            "mypy~=2.4.1",
            "types-PyYAML",
            "hypothesis",
            "websockets",
        ],
        "study": STUDY,
        "live": LIVE,
    },
    zip_safe=False,
    entry_points={
        "console_scripts": [
            "press_plant = hydro_press_control.nodes.press_plant:main",
            "pressure_controller = hydro_press_control.nodes.pressure_controller:main",
            "reference_governor = hydro_press_control.nodes.reference_governor:main",
            "pressure_profile = hydro_press_control.nodes.pressure_profile:main",
            "bag_recorder = hydro_press_control.nodes.bag_recorder:main",
            "hydro-press-sim = hydro_press_control.cli.sim:main",
            "hydro-press-demo = hydro_press_control.cli.demo:main",
            "hydro-press-analyze = hydro_press_control.cli.analyze:main",
            "hydro-press-bound = hydro_press_control.cli.bound:main",
            "hydro-press-study = hydro_press_control.cli.study:main",
            "hydro-press-foxglove = hydro_press_control.nodes.foxglove_bridge:main",
            "hydro-press-live-view = hydro_press_control.cli.live_view:main",
            "hydro-press-driver-check = hydro_press_control.cli.driver_check:main",
            "hydro-press-identify = hydro_press_control.cli.identify:main",
            "hydro-press-tune = hydro_press_control.cli.tune:main",
        ],
    },
)
