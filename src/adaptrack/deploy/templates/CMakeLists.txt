# adaptrack's exported controller: a shared library against the installed Pinocchio's compiled
# instantiations (libpinocchio_default), not a rebuild of its templates.
#
#   cmake -S . -B build -DPINOCCHIO_PREFIX=<prefix> && cmake --build build
#
# PINOCCHIO_PREFIX holds include/pinocchio and lib/libpinocchio_default (pip's `pin` wheel:
# python3 -c "import pathlib, pinocchio; print(pathlib.Path(pinocchio.__file__).resolve().parents[4])").
cmake_minimum_required(VERSION 3.16)
project(adaptrack_controller CXX)

if(NOT PINOCCHIO_PREFIX)
  execute_process(
    COMMAND python3 -c "import pathlib, pinocchio; print(pathlib.Path(pinocchio.__file__).resolve().parents[4])"
    OUTPUT_VARIABLE PINOCCHIO_PREFIX OUTPUT_STRIP_TRAILING_WHITESPACE)
endif()
find_library(PINOCCHIO_DEFAULT pinocchio_default PATHS ${PINOCCHIO_PREFIX}/lib NO_DEFAULT_PATH REQUIRED)

add_library(adaptrack_controller SHARED src/adaptrack_controller.cpp)
set_target_properties(adaptrack_controller PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON
                      LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR} BUILD_RPATH ${PINOCCHIO_PREFIX}/lib
                      INSTALL_RPATH ${PINOCCHIO_PREFIX}/lib)
target_include_directories(adaptrack_controller PUBLIC include PRIVATE ${PINOCCHIO_PREFIX}/include
                           ${PINOCCHIO_PREFIX}/include/eigen3)
target_compile_definitions(adaptrack_controller PRIVATE NDEBUG PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION
                           BOOST_MPL_LIMIT_LIST_SIZE=30 BOOST_MPL_LIMIT_VECTOR_SIZE=30
                           BOOST_MPL_CFG_NO_PREPROCESSED_HEADERS BOOST_FUSION_INVOKE_MAX_ARITY=12)
# -ffp-contract=off, no fast-math: the arithmetic of adaptrack's engines (docs/deploy.md).
target_compile_options(adaptrack_controller PRIVATE -O2 -ffp-contract=off -w)
target_link_libraries(adaptrack_controller PRIVATE ${PINOCCHIO_DEFAULT})
if(CMAKE_SYSTEM_NAME STREQUAL "Linux")  # a missing Pinocchio instantiation fails the build, by name
  target_link_options(adaptrack_controller PRIVATE -Wl,--no-undefined)
endif()
install(TARGETS adaptrack_controller)
install(FILES include/adaptrack_controller.h include/adaptrack_controller.hpp DESTINATION include)
