# The ros2_control-shaped controller against the stand-in interfaces:
#   cmake -S examples/cpp -B build/cpp -DCMAKE_PREFIX_PATH=PREFIX && cmake --build build/cpp
#   build/cpp/avservo_ros_demo examples/c/sec6.toml
cmake_minimum_required(VERSION 3.16)
project(avservo_ros_example CXX)
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)

find_package(avservo 0.1 REQUIRED)

add_executable(avservo_ros_demo main.cpp)
target_compile_options(avservo_ros_demo PRIVATE -Wall -Wextra)
target_link_libraries(avservo_ros_demo PRIVATE avservo::avservo)
