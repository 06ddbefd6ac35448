# The C example against an installed avservo (scripts/build-c PREFIX):
#   cmake -S examples/c -B build/c -DCMAKE_PREFIX_PATH=PREFIX && cmake --build build/c
#   build/c/loop examples/c/sec6.toml
cmake_minimum_required(VERSION 3.16)
project(avservo_c_example C)

find_package(avservo 0.1 REQUIRED)

add_executable(loop loop.c)
target_link_libraries(loop PRIVATE avservo::avservo m)

# the same program linked statically against libavservo_c.a
add_executable(loop_static loop.c)
target_link_libraries(loop_static PRIVATE avservo::avservo_static m)
