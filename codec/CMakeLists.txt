# millsim_codec: every JSON <-> core-struct conversion, shared by the
# `millsim` command and the `millsimd` daemon so that a job gives the same
# JSON text through either door: job specs (codec.c), results
# (result_json.c), fits (fit_json.c), experiment sets and gap reports (gap_json.c), gap options (gap_json_opts.c), the
# number printer (jsonout.c) and the bounded string builder it prints into
# (strbuf.c). It depends on the core and jansson only.
pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
file(GLOB MS_CODEC_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c)
add_library(millsim_codec STATIC ${MS_CODEC_SOURCES})
target_include_directories(millsim_codec PUBLIC ${PROJECT_SOURCE_DIR}/include
                           PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(millsim_codec PUBLIC millsim_core PkgConfig::JANSSON)
