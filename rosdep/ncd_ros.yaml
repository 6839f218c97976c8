# rosdep has no key for hdbscan; add this file to your rosdep sources
# (echo "yaml file://$PWD/rosdep/ncd_ros.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-ncd-ros.list
#  && rosdep update) so `rosdep install --from-paths src` installs it from PyPI.
python3-hdbscan-pip:
  ubuntu:
    pip:
      packages: [hdbscan]
  debian:
    pip:
      packages: [hdbscan]
