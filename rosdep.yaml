# rosdep keys for the dependencies that rosdistro does not define.
# Use: echo "yaml file://$PWD/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-hydro-press.list
#      rosdep update && rosdep install --from-paths . --ignore-src -y
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
# hydro-press-study (optional): Dask's distributed scheduler and pyarrow, from PyPI.
python3-dask-distributed-pip:
  debian:
    pip:
      packages: ["dask[distributed]"]
  ubuntu:
    pip:
      packages: ["dask[distributed]"]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
