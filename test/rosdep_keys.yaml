# The rosdep keys package.xml declares, each with the ros/rosdistro file it was found in
# (test/test_package_xml.py holds package.xml to this list: change both together).
#
# Checked on 2026-12-21 in ros/rosdistro at these file versions:
#   rosdep/python.yaml       000730dc5f916eb05b15d3f183bd1c17bf1b4722
#   jazzy/distribution.yaml  c3fd5fbf7f7fe347aa87ee8dd3fb99c1e632b223
# A ROS package is a key when jazzy/distribution.yaml releases it (the repository is named);
# a system or pip key is a top-level entry of rosdep/python.yaml (rosdep/base.yaml holds
# none of the keys below).
source: ros/rosdistro
distro: jazzy
keys:
  rclpy: {file: jazzy/distribution.yaml, repository: rclpy}
  builtin_interfaces: {file: jazzy/distribution.yaml, repository: rcl_interfaces}
  rcl_interfaces: {file: jazzy/distribution.yaml, repository: rcl_interfaces}
  rosgraph_msgs: {file: jazzy/distribution.yaml, repository: rcl_interfaces}
  lifecycle_msgs: {file: jazzy/distribution.yaml, repository: rcl_interfaces}
  std_msgs: {file: jazzy/distribution.yaml, repository: common_interfaces}
  sensor_msgs: {file: jazzy/distribution.yaml, repository: common_interfaces}
  diagnostic_msgs: {file: jazzy/distribution.yaml, repository: common_interfaces}
  ament_flake8: {file: jazzy/distribution.yaml, repository: ament_lint}
  ament_pep257: {file: jazzy/distribution.yaml, repository: ament_lint}
  ament_copyright: {file: jazzy/distribution.yaml, repository: ament_lint}
  ament_xmllint: {file: jazzy/distribution.yaml, repository: ament_lint}
  ament_index_python: {file: jazzy/distribution.yaml, repository: ament_index}
  python3-numpy: {file: rosdep/python.yaml, pypi: numpy}
  python3-scipy: {file: rosdep/python.yaml, pypi: scipy}
  python3-matplotlib: {file: rosdep/python.yaml, pypi: matplotlib}
  python3-tqdm: {file: rosdep/python.yaml, pypi: tqdm}
  python3-yaml: {file: rosdep/python.yaml, pypi: pyyaml}
  # an alias of python-cvxpy-pip (pip: cvxpy on debian, fedora, ubuntu)
  python3-cvxpy-pip: {file: rosdep/python.yaml, pypi: cvxpy}
  # pip: casadi (there is no python3-casadi-pip)
  casadi-pip: {file: rosdep/python.yaml, pypi: casadi}
  python3-catkin-pkg: {file: rosdep/python.yaml, pypi: catkin_pkg}
  python3-pytest: {file: rosdep/python.yaml, pypi: pytest}
  python3-hypothesis: {file: rosdep/python.yaml, pypi: hypothesis}
# Python dependencies without a key in either file (no clarabel, rosbags, highspy, mcap or do-mpc
# entry, with or without python3- and -pip): installed with pip, as package.xml's comment
# and the README say.
pip_only:
  clarabel: run
  rosbags: run
  tzdata: run           # not looked up in ros/rosdistro; zoneinfo needs it only without the system's tz database
  highspy: run          # the production backend's per-step solver
  mcap: test
  mcap-ros2-support: test
  do-mpc: test
