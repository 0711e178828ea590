# Host build of the AmoeBot firmware core: unit tests (doctest), libFuzzer targets
# (clang, ASan + UBSan) and the stand-in-header type check of the sketch and HAL.
# Driven by tests/firmware/test_cpp.py; by hand:
#   cmake -S firmware -B build/firmware && cmake --build build/firmware -j2 && ctest --test-dir build/firmware
cmake_minimum_required(VERSION 3.16)
project(amoebot_firmware CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
option(AMB_FUZZ "build the libFuzzer targets (needs clang)" OFF)
option(AMB_STANDIN "type-check the sketch and HAL against stand-in Arduino headers" ON)

find_package(Python3 REQUIRED COMPONENTS Interpreter)
find_path(DOCTEST_INCLUDE doctest/doctest.h REQUIRED)

set(CORE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/amoebot/src/core)
file(GLOB CORE_SOURCES ${CORE_DIR}/*.cpp)
set(CORE_FLAGS -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion -Werror
    -fno-exceptions -fno-rtti)

add_library(amb_core STATIC ${CORE_SOURCES})
target_include_directories(amb_core PUBLIC ${CORE_DIR})
target_compile_options(amb_core PRIVATE ${CORE_FLAGS})

# shared vectors -> C++ include, regenerated when the JSON or the table changes
set(VEC_JSON ${CMAKE_CURRENT_SOURCE_DIR}/../shared/vectors/protocol_v2.json)
set(PROTO_TOML ${CMAKE_CURRENT_SOURCE_DIR}/../shared/protocol.toml)
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/gen/vectors.inc
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/gen
  COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/host/vectors_to_cpp.py
          ${PROTO_TOML} ${VEC_JSON} ${CMAKE_CURRENT_BINARY_DIR}/gen/vectors.inc
  DEPENDS ${VEC_JSON} ${PROTO_TOML} ${CMAKE_CURRENT_SOURCE_DIR}/host/vectors_to_cpp.py)

add_executable(core_tests host/tests/test_core.cpp ${CMAKE_CURRENT_BINARY_DIR}/gen/vectors.inc)
target_include_directories(core_tests PRIVATE ${DOCTEST_INCLUDE} ${CMAKE_CURRENT_BINARY_DIR}/gen)
target_link_libraries(core_tests PRIVATE amb_core)
enable_testing()
add_test(NAME core_tests COMMAND core_tests)

if(AMB_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "AMB_FUZZ needs clang++ (libFuzzer)")
  endif()
  set(SAN -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=undefined -g -O1)
  foreach(target fuzz_v2 fuzz_legacy)
    add_executable(${target} host/fuzz/${target}.cpp ${CORE_SOURCES})
    target_include_directories(${target} PRIVATE ${CORE_DIR})
    target_compile_options(${target} PRIVATE ${SAN} -fno-exceptions -fno-rtti)
    target_link_options(${target} PRIVATE ${SAN})
  endforeach()
endif()

if(AMB_STANDIN)
  # A TYPE CHECK, not an emulation: the sketch and HAL compile against the project's own
  # minimal declarations of the Arduino, WiFiNINA, Dynamixel2Arduino, Servo and FreeRTOS
  # APIs they call (host/standin/). arduino-cli prepends Arduino.h to the .ino; so do we.
  set(INO ${CMAKE_CURRENT_SOURCE_DIR}/amoebot/amoebot.ino)
  set(INO_CPP ${CMAKE_CURRENT_BINARY_DIR}/gen/amoebot_ino.cpp)
  add_custom_command(
    OUTPUT ${INO_CPP}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/gen
    COMMAND ${CMAKE_COMMAND} -DINO=${INO} -DOUT=${INO_CPP} -P ${CMAKE_CURRENT_SOURCE_DIR}/host/ino_to_cpp.cmake
    DEPENDS ${INO} ${CMAKE_CURRENT_SOURCE_DIR}/host/ino_to_cpp.cmake)
  file(GLOB HAL_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/amoebot/src/hal/*.cpp)
  add_library(standin_typecheck OBJECT ${INO_CPP} ${HAL_SOURCES})
  target_include_directories(standin_typecheck PRIVATE
    ${CMAKE_CURRENT_SOURCE_DIR}/host/standin ${CMAKE_CURRENT_SOURCE_DIR}/amoebot)
  target_compile_definitions(standin_typecheck PRIVATE AMB_STANDIN_TYPECHECK=1)
  target_compile_options(standin_typecheck PRIVATE -Wall -Wextra -Werror -fno-exceptions -fno-rtti)
endif()
