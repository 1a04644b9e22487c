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

# The back-to-back runner written by `etcgen emit --tests` (ETC_SOURCES_DIR/tests), run by CTest:
# on the host, and cross-compiled for QEMU's mps2-an386 (Cortex-M4F) where qemu-system-arm is
# installed (semihosting ends QEMU with status 0 on pass).
#   cmake -S . -B build/host -DETC_SOURCES_DIR=<dir> && cmake --build build/host
#   ctest --test-dir build/host --output-on-failure
set(ETC_TESTS_DIR "${ETC_SOURCES_DIR}/tests")
if(EXISTS "${ETC_TESTS_DIR}/etc_test_runner.c")
  enable_testing()
  set(ETC_TEST_SOURCES "${ETC_TESTS_DIR}/etc_vectors.c" "${ETC_TESTS_DIR}/etc_test_runner.c")
  if(CMAKE_CROSSCOMPILING)
    set(ETC_PIL_DIR "${CMAKE_CURRENT_SOURCE_DIR}/firmware/pil")
    add_executable(etc_test_qemu ${ETC_TEST_SOURCES} "${ETC_TESTS_DIR}/etc_test_qemu.c"
                   "${ETC_PIL_DIR}/startup.c")
    target_link_options(etc_test_qemu PRIVATE -nostartfiles --specs=nano.specs
                        --specs=nosys.specs -Wl,--gc-sections "-T${ETC_PIL_DIR}/mps2_an386.ld")
    set(ETC_TEST_TARGET etc_test_qemu)
  else()
    add_executable(etc_test_host ${ETC_TEST_SOURCES} "${ETC_TESTS_DIR}/etc_test_host.c")
    set(ETC_TEST_TARGET etc_test_host)
  endif()
  target_include_directories(${ETC_TEST_TARGET} PRIVATE "${ETC_TESTS_DIR}")
  target_compile_options(${ETC_TEST_TARGET} PRIVATE ${ETC_C_FLAGS})
  target_link_libraries(${ETC_TEST_TARGET} PRIVATE etc_controller m)
  if(NOT CMAKE_CROSSCOMPILING)
    add_test(NAME etc_back_to_back_host COMMAND etc_test_host)
  else()
    find_program(ETC_QEMU qemu-system-arm)
    if(ETC_QEMU)
      add_test(NAME etc_back_to_back_qemu
               COMMAND ${ETC_QEMU} -machine mps2-an386 -cpu cortex-m4 -semihosting -display none
                       -monitor none -serial none -kernel $<TARGET_FILE:etc_test_qemu>)
      set_tests_properties(etc_back_to_back_qemu PROPERTIES TIMEOUT 900)
    endif()
  endif()
endif()
