# Workaround for ROS 2 Jazzy installed from pip wheels (see the top-level README, "Set-up").
#
# The wheels export imported targets such as
#   geometry_msgs::geometry_msgs__rosidl_generator_py
# whose INTERFACE_INCLUDE_DIRECTORIES are the wheel builder's absolute paths
# (/opt/python/cp311-cp311/include/python3.11 and .../site-packages/numpy/_core/include).
# CMake's generate step rejects imported targets that name non-existent paths. These paths are
# literals in the venv's share/*/cmake/export_*Export.cmake files, so no cache variable
# changes them. Instead of editing the venv, this file defers a fix-up to the end of
# configuration: every imported target's include list loses its /opt/python/ entries and gains
# this interpreter's Python and NumPy include directories.
#
# Under a normal ROS 2 install no target names /opt/python/, so nothing changes.

function(_geosync_fix_wheel_include_dirs)
  get_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" PROPERTY IMPORTED_TARGETS)
  set(_needs_fix FALSE)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs AND "${_dirs}" MATCHES "/opt/python/")
      set(_needs_fix TRUE)
    endif()
  endforeach()
  if(NOT _needs_fix)
    return()
  endif()
  find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs AND "${_dirs}" MATCHES "/opt/python/")
      list(FILTER _dirs EXCLUDE REGEX "^/opt/python/")
      list(APPEND _dirs ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      list(REMOVE_DUPLICATES _dirs)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_dirs}")
      message(STATUS "geosync: repaired wheel include paths of ${_target}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" CALL _geosync_fix_wheel_include_dirs)
