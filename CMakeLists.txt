cmake_minimum_required(VERSION 3.0.2)
project(smach_introspection)

# Catkin build of the ROS package. Day-to-day work does not need it: `make setup`
# installs the Python package editable and generates the messages with
# tools/gen_msgs.py. This file is for catkin workspaces (catkin_make / install).

find_package(catkin REQUIRED COMPONENTS
  message_generation
  rospy
  std_msgs
  geometry_msgs
  sensor_msgs
)

# Reads packages/package_dir from setup.py (src layout).
catkin_python_setup()

# No FILES list: genmsg globs msg/*.msg and srv/*.srv, like tools/gen_msgs.py,
# so adding a message needs no edit here (re-run cmake to pick it up).
add_message_files(DIRECTORY msg)
add_service_files(DIRECTORY srv)
generate_messages(DEPENDENCIES std_msgs geometry_msgs sensor_msgs)

catkin_package(
  CATKIN_DEPENDS message_runtime rospy std_msgs geometry_msgs sensor_msgs
)

# Executable nodes. Guarded so the package configures before scripts/ exists.
file(GLOB _scripts ${PROJECT_SOURCE_DIR}/scripts/*)
if(_scripts)
  catkin_install_python(PROGRAMS ${_scripts}
    DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
endif()

foreach(_dir launch config)
  if(EXISTS ${PROJECT_SOURCE_DIR}/${_dir})
    install(DIRECTORY ${_dir} DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})
  endif()
endforeach()

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  add_rostest(test/rostest/example.test)
  add_rostest(test/rostest/sim_topics.test)
  # Needs trained models in $SMACH_INTROSPECTION_TEST_MODELS (test_introspection_nodes.py trains them).
  add_rostest(test/rostest/introspection.test)
  # Needs models in $SMACH_INTROSPECTION_RECOVERY_MODELS (test_recovery_nodes.py trains them).
  add_rostest(test/rostest/recovery.test)
endif()
