pkg_check_modules(JANSSON REQUIRED IMPORTED_TARGET jansson)
pkg_check_modules(MHD REQUIRED IMPORTED_TARGET libmicrohttpd)
find_package(SQLite3 REQUIRED)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)

# millsim_codec: JSON <-> core structs, shared by the CLI and the daemon.
add_library(millsim_codec STATIC codec.c)
target_include_directories(millsim_codec PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(millsim_codec PUBLIC millsim_core PkgConfig::JANSSON)

# millsim_server: everything of the daemon but main.c, so tests link it.
file(GLOB MS_SERVER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.c)
list(REMOVE_ITEM MS_SERVER_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/main.c
     ${CMAKE_CURRENT_SOURCE_DIR}/codec.c)
if(MS_SERVER_SOURCES)
  add_library(millsim_server STATIC ${MS_SERVER_SOURCES})
  target_include_directories(millsim_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(millsim_server PRIVATE
    MS_SCHEMA_DIR="${PROJECT_SOURCE_DIR}/schema")
  target_link_libraries(millsim_server PUBLIC millsim_codec millsim_core
    PkgConfig::MHD PkgConfig::JANSSON SQLite::SQLite3 OpenSSL::Crypto
    Threads::Threads)
endif()
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/main.c)
  add_executable(millsimd main.c)
  target_link_libraries(millsimd PRIVATE millsim_server)
  install(TARGETS millsimd RUNTIME DESTINATION bin)
endif()
