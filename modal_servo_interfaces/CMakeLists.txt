cmake_minimum_required(VERSION 3.8)
project(modal_servo_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ServoStatus.msg"
  "action/ServoToShape.action"
  "action/RunTask.action"
  DEPENDENCIES std_msgs geometry_msgs sensor_msgs
)

# The ROS 2 Jazzy wheels on PyPI export the include paths of the machine they were built on
# (/opt/python/...): an interface dependency's include path that does not exist here is dropped.
# On a normal Jazzy install every path exists and nothing changes.
foreach(dep std_msgs geometry_msgs sensor_msgs builtin_interfaces action_msgs
    unique_identifier_msgs service_msgs)
  foreach(suffix rosidl_generator_py rosidl_typesupport_c rosidl_generator_c)
    set(target ${dep}::${dep}__${suffix})
    if(TARGET ${target})
      get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
      if(dirs)
        set(kept "")
        foreach(dir IN LISTS dirs)
          if(EXISTS "${dir}" OR dir MATCHES "^\\$<")
            list(APPEND kept "${dir}")
          endif()
        endforeach()
        set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
      endif()
    endif()
  endforeach()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
