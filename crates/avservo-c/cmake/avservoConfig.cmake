# find_package(avservo): the avservo C API installed by scripts/build-c PREFIX.
# Targets: avservo::avservo (shared, libavservo_c.so) and avservo::avservo_static (libavservo_c.a).
get_filename_component(_avservo_prefix "${CMAKE_CURRENT_LIST_DIR}/../../.." ABSOLUTE)
if(NOT TARGET avservo::avservo)
  add_library(avservo::avservo SHARED IMPORTED)
  set_target_properties(avservo::avservo PROPERTIES
    IMPORTED_LOCATION "${_avservo_prefix}/lib/libavservo_c.so"
    IMPORTED_SONAME "libavservo_c.so"
    INTERFACE_INCLUDE_DIRECTORIES "${_avservo_prefix}/include")
  add_library(avservo::avservo_static STATIC IMPORTED)
  # what a Rust static library needs from the system (rustc --print native-static-libs)
  set_target_properties(avservo::avservo_static PROPERTIES
    IMPORTED_LOCATION "${_avservo_prefix}/lib/libavservo_c.a"
    INTERFACE_INCLUDE_DIRECTORIES "${_avservo_prefix}/include"
    INTERFACE_LINK_LIBRARIES "gcc_s;util;rt;pthread;m;dl;c")
endif()
unset(_avservo_prefix)
