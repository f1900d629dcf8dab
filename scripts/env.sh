# Source this file to use the workspace in the current shell:  source scripts/env.sh
# It works with ROS 2 Jazzy from /opt/ros/jazzy or from the PyPI wheels in .venv.
_achord_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
_achord_venv="$_achord_root/.venv"
# ROS setup scripts read unset variables: relax `set -u` while they run, restore it after.
case $- in *u*) _achord_nounset=1; set +u ;; *) _achord_nounset= ;; esac

if [ -f /opt/ros/jazzy/setup.bash ]; then
  # shellcheck disable=SC1091
  source /opt/ros/jazzy/setup.bash
else
  # The wheels re-execute every Python process once to set LD_LIBRARY_PATH; setting it here
  # (and the guard variable) saves that re-exec in every node and test.
  _achord_site="$("$_achord_venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])' 2>/dev/null)"
  _achord_libs="$_achord_venv/lib"
  for _d in "$_achord_site"/ros_*.libs; do
    [ -d "$_d" ] && _achord_libs="$_achord_libs:$_d"
  done
  export LD_LIBRARY_PATH="$_achord_libs${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
  export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
  export AMENT_PREFIX_PATH="$_achord_venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
  export CMAKE_PREFIX_PATH="$_achord_venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
  export ROS_DISTRO=jazzy
  unset _achord_site _achord_libs _d
fi
export PATH="$_achord_venv/bin:$PATH"
export VIRTUAL_ENV="$_achord_venv"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
if [ -f "$_achord_root/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$_achord_root/install/setup.bash"
fi
[ -n "$_achord_nounset" ] && set -u
unset _achord_root _achord_venv _achord_nounset
