# rosdep has no keys for hdbscan and hmmlearn; add this file to your rosdep sources
# (echo "yaml file://$PWD/rosdep/ncd_ros.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-ncd-ros.list
#  && rosdep update) so `rosdep install --from-paths src` installs it from PyPI.
python3-hdbscan-pip:
  ubuntu:
    pip:
      packages: [hdbscan]
  debian:
    pip:
      packages: [hdbscan]
python3-hmmlearn-pip:
  ubuntu:
    pip:
      packages: [hmmlearn]
  debian:
    pip:
      packages: [hmmlearn]
