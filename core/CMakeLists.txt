# The core: three subsystems, each a static library of its own folder with
# one-way dependencies (scripts/deps.sh checks them):
#   millsim_dem     dem/     the DEM engine: specs, mills, chambers and
#                            meshes, contact law, integrator, measurements
#   millsim_models  models/  model equations, fits, transfer search (uses
#                            the DEM's public types, never runs it)
#   millsim_grind   grind/   breakage kinetics: active mass, breakage
#                            probability, selection rates from the DEM's
#                            spectra, the batch grinding equation, the fit
#                            (uses the DEM's public types and its chamber
#                            surface, never runs it)
#   millsim_gap     gap/     the sim-to-real gap method and its virtual lab
#                            (may use the DEM and the models)
# Pure C11 + libm + POSIX threads: no HTTP, SQL or JSON. The public API is
# include/millsim/{dem,models,gap}/; every header in a subsystem's folder is
# private to it (the physics tests add the folder to their include path).
function(ms_core_lib name dir)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/*.c)
  add_library(${name} STATIC ${srcs})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR}/include
                             PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/${dir})
  target_link_libraries(${name} PUBLIC m)
endfunction()

ms_core_lib(millsim_dem dem)
ms_core_lib(millsim_models models)
ms_core_lib(millsim_grind grind)
ms_core_lib(millsim_gap gap)
target_link_libraries(millsim_models PUBLIC millsim_dem)
target_link_libraries(millsim_grind PUBLIC millsim_dem)
target_link_libraries(millsim_gap PUBLIC millsim_models millsim_grind millsim_dem)

# The force loop's worker team is POSIX threads (core/dem/dem_team.c).
target_link_libraries(millsim_dem PUBLIC Threads::Threads)
# Optimisation follows the build type (Release: -O3 from
# CMAKE_C_FLAGS_RELEASE; Debug: -O0), for the DEM library as for the rest.
# Every implicit conversion that may change a value is spelled out in the
# DEM (the casts change no result: the fixed jobs' JSON stays identical).
target_compile_options(millsim_dem PRIVATE -Wconversion)
# No fused multiply-add anywhere in the DEM (GCC's default in ISO C mode,
# clang's is "on"): the scalar and the AVX2 pair law (core/dem/dem_simd.c)
# are the same IEEE operations in the same order, so they agree bit for bit.
target_compile_options(millsim_dem PRIVATE -ffp-contract=off)

# millsim_core: the four together, for the layers above that use them all.
add_library(millsim_core INTERFACE)
target_link_libraries(millsim_core INTERFACE millsim_gap millsim_grind
                      millsim_models millsim_dem)

# The private header folders, for the physics tests only.
set(MS_CORE_PRIVATE_INCLUDES ${CMAKE_CURRENT_SOURCE_DIR}/dem
    ${CMAKE_CURRENT_SOURCE_DIR}/models ${CMAKE_CURRENT_SOURCE_DIR}/grind
    ${CMAKE_CURRENT_SOURCE_DIR}/gap
    PARENT_SCOPE)
