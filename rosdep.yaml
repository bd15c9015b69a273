# rosdep key for the one dependency that rosdistro does not define.
# Use: echo "yaml file://$PWD/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-hydro-press.list
#      rosdep update && rosdep install --from-paths . --ignore-src -y
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
