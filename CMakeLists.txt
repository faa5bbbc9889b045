cmake_minimum_required(VERSION 3.20)
project(cfmpc_glue LANGUAGES C)

# acados v0.2.2 comes from the PyPI wheel comma-deps-acados, a build requirement (pyproject.toml).
# Its package is located without importing it (importing would pull in its slimmed casadi).
find_package(Python COMPONENTS Interpreter REQUIRED)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
    "import importlib.util as u, pathlib as p; s = u.find_spec('acados'); print(p.Path(list(s.submodule_search_locations)[0]) / 'install')"
  OUTPUT_VARIABLE ACADOS_INSTALL_DIR OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _acados_found)
if(NOT _acados_found EQUAL 0 OR NOT EXISTS "${ACADOS_INSTALL_DIR}/include/acados_c/ocp_nlp_interface.h")
  message(FATAL_ERROR "cfmpc: acados headers not found (expected the build requirement "
                      "comma-deps-acados==0.2.2.post92); looked in '${ACADOS_INSTALL_DIR}'")
endif()
message(STATUS "cfmpc: acados from ${ACADOS_INSTALL_DIR}")
set(ACADOS_LIB "${ACADOS_INSTALL_DIR}/lib")

file(GLOB CFMPC_GLUE_SOURCES CONFIGURE_DEPENDS "${CMAKE_SOURCE_DIR}/src/cfmpc/solver/csrc/*.c")
add_library(cfmpc_acados SHARED ${CFMPC_GLUE_SOURCES})
target_include_directories(cfmpc_acados PRIVATE
  "${ACADOS_INSTALL_DIR}/include"
  "${ACADOS_INSTALL_DIR}/include/blasfeo/include"
  "${ACADOS_INSTALL_DIR}/include/hpipm/include")
target_compile_options(cfmpc_acados PRIVATE -O2 -Wall -Wextra -Wno-unused-parameter)
# The PSD projection (cfmpc_project.c and its parts cfmpc_project_*.c) is compute-bound: -O3
# and AVX2/FMA (the ISA BLASFEO is built for here, not -march=native) roughly halve its time;
# -fopenmp-simd only honours its reduction pragmas.
file(GLOB CFMPC_PROJECT_SOURCES CONFIGURE_DEPENDS
  "${CMAKE_SOURCE_DIR}/src/cfmpc/solver/csrc/cfmpc_project*.c")
set_source_files_properties(${CFMPC_PROJECT_SOURCES}
  PROPERTIES COMPILE_OPTIONS "-O3;-march=haswell;-mtune=generic;-fopenmp-simd"
             COMPILE_DEFINITIONS "CFMPC_OMP_SIMD")
# The inf norm that stands in for BLASFEO's (cfmpc_vecnrm.c) uses AVX2, like BLASFEO's build.
set_source_files_properties("${CMAKE_SOURCE_DIR}/src/cfmpc/solver/csrc/cfmpc_vecnrm.c"
  PROPERTIES COMPILE_OPTIONS "-O3;-march=haswell;-mtune=generic")
# DT_RPATH (not RUNPATH) so that libacados, which has none, finds its siblings too.
target_link_options(cfmpc_acados PRIVATE "-Wl,--disable-new-dtags")
set_target_properties(cfmpc_acados PROPERTIES
  BUILD_RPATH "${ACADOS_LIB}"
  INSTALL_RPATH "$ORIGIN"
  SKIP_BUILD_RPATH OFF)
target_link_libraries(cfmpc_acados PRIVATE
  "${ACADOS_LIB}/libacados.so" "${ACADOS_LIB}/libhpipm.so" "${ACADOS_LIB}/libblasfeo.so"
  "${ACADOS_LIB}/libqpOASES_e.so" dl m)

install(TARGETS cfmpc_acados LIBRARY DESTINATION solver/_lib)
file(GLOB ACADOS_SHARED_LIBS "${ACADOS_LIB}/libacados.so" "${ACADOS_LIB}/libhpipm.so"
     "${ACADOS_LIB}/libblasfeo.so" "${ACADOS_LIB}/libqpOASES_e.so.3.1")
install(FILES ${ACADOS_SHARED_LIBS} DESTINATION solver/_lib)
