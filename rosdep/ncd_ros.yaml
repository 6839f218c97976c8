# rosdep has no keys for these seven PyPI packages (hdbscan, hmmlearn, mcap, zstandard, lz4, apsw, threadpoolctl);
# add this file to your rosdep sources
# (echo "yaml file://$PWD/rosdep/ncd_ros.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-ncd-ros.list
#  && rosdep update) so `rosdep install --from-paths src` installs them from PyPI. The README's robot install
# uses a venv and requirements-robot.txt instead (pinned, and allowed on Ubuntu 24.04, which refuses system pip).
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
python3-mcap-pip:
  ubuntu:
    pip:
      packages: [mcap]
  debian:
    pip:
      packages: [mcap]
python3-zstandard-pip:
  ubuntu:
    pip:
      packages: [zstandard]
  debian:
    pip:
      packages: [zstandard]
python3-lz4-pip:
  ubuntu:
    pip:
      packages: [lz4]
  debian:
    pip:
      packages: [lz4]
python3-apsw-pip:
  ubuntu:
    pip:
      packages: [apsw]
  debian:
    pip:
      packages: [apsw]
python3-threadpoolctl-pip:
  ubuntu:
    pip:
      packages: [threadpoolctl]
  debian:
    pip:
      packages: [threadpoolctl]
