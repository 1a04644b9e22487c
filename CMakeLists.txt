# etcgen C build. The host shared library for the SIL bench and the Cortex-M4F cross build are
# built from the sources that `etcgen emit` writes; see the code generation issue. Until those
# targets exist this project only checks the toolchain.
cmake_minimum_required(VERSION 3.20)
project(etcgen C)
set(CMAKE_C_STANDARD 99)
set(CMAKE_C_STANDARD_REQUIRED ON)
