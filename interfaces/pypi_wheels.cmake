# The PyPI wheels of ROS 2 Jazzy export, in their <pkg>__rosidl_generator_py targets, the Python
# include directory of the machine that built them (/opt/python/...), which CMake refuses when it
# does not exist. This keeps only the directories that exist here: a no-op on an apt install.
function(keep_existing_include_dirs)
  foreach(_dep ${ARGN})
    set(_target ${_dep}::${_dep}__rosidl_generator_py)
    if(TARGET ${_target})
      get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
      set(_kept)
      foreach(_dir ${_dirs})
        if(EXISTS "${_dir}")
          list(APPEND _kept "${_dir}")
        endif()
      endforeach()
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
endfunction()

# find_package each message package a package of interfaces depends on, then keep its include
# directories that exist (the one piece of set-up both packages here share).
macro(find_message_dependencies)
  find_package(ament_cmake REQUIRED)
  find_package(rosidl_default_generators REQUIRED)
  foreach(_dep ${ARGN})
    find_package(${_dep} REQUIRED)
  endforeach()
  keep_existing_include_dirs(${ARGN})
endmacro()
