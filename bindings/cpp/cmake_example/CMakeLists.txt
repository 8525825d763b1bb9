# A C++ program using an installed rtanim through its CMake package:
#   cmake -S . -B build -DCMAKE_PREFIX_PATH=/where/rtanim/is/installed
#   cmake --build build && ./build/rtanim_example
cmake_minimum_required(VERSION 3.16)
project(rtanim_example LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

find_package(rtanim 0.1 REQUIRED)
message(STATUS "rtanim ${rtanim_VERSION} from ${rtanim_DIR}")

# Linked against the shared library (found at run time through the build tree's rpath).
add_executable(rtanim_example main.cpp)
target_link_libraries(rtanim_example PRIVATE rtanim::rtanim)

# The same program linked statically against librtanim.a.
add_executable(rtanim_example_static main.cpp)
target_link_libraries(rtanim_example_static PRIVATE rtanim::rtanim_static)

if(CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_compile_options(rtanim_example PRIVATE -Wall -Wextra -Werror)
  target_compile_options(rtanim_example_static PRIVATE -Wall -Wextra -Werror)
endif()
