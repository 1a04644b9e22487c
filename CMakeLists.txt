# etcgen C build: the sources written by etcgen (ETC_SOURCES_DIR) plus the hand-written
# firmware/ C, as a static library (host or Cortex-M4F) and, on the host, a shared library for
# the SIL bench. Warnings are errors on both compilers.
#
#   host:  cmake -S . -B build/host -DETC_SOURCES_DIR=<dir>
#   MCU:   cmake -S . -B build/m4 -DETC_SOURCES_DIR=<dir> \
#                -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake [-DETC_OPT=-O2]
cmake_minimum_required(VERSION 3.20)
project(etcgen C)

set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
set(ETC_SOURCES_DIR "" CACHE PATH "directory of the C sources written by etcgen")
set(ETC_OPT "-Os" CACHE STRING "optimisation flag of the controller build (-Os or -O2)")
if(NOT ETC_SOURCES_DIR)
  message(FATAL_ERROR "set -DETC_SOURCES_DIR to the directory written by etcgen")
endif()

file(GLOB ETC_GENERATED_SOURCES CONFIGURE_DEPENDS "${ETC_SOURCES_DIR}/etc_*.c")
set(ETC_FIRMWARE_SOURCES "${CMAKE_CURRENT_SOURCE_DIR}/firmware/pid/etc_pid.c")
set(ETC_C_FLAGS -Wall -Wextra -Werror -pedantic -ffp-contract=off ${ETC_OPT})

add_library(etc_controller STATIC ${ETC_GENERATED_SOURCES} ${ETC_FIRMWARE_SOURCES})
target_include_directories(etc_controller PUBLIC "${ETC_SOURCES_DIR}"
                           "${CMAKE_CURRENT_SOURCE_DIR}/firmware/pid")
target_compile_options(etc_controller PRIVATE ${ETC_C_FLAGS})

if(CMAKE_CROSSCOMPILING)
  # flash = .text + .rodata + .data, RAM = .data + .bss of the controller objects
  add_custom_target(etc_size ALL
    COMMAND ${CMAKE_SIZE} -t $<TARGET_FILE:etc_controller>
    DEPENDS etc_controller VERBATIM)
else()
  add_library(etc_controller_shared SHARED ${ETC_GENERATED_SOURCES} ${ETC_FIRMWARE_SOURCES})
  target_include_directories(etc_controller_shared PUBLIC "${ETC_SOURCES_DIR}"
                             "${CMAKE_CURRENT_SOURCE_DIR}/firmware/pid")
  target_compile_options(etc_controller_shared PRIVATE ${ETC_C_FLAGS})
  target_link_libraries(etc_controller_shared PRIVATE m)
endif()
