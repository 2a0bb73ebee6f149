# Gap diagnosis (issue 5). test_gap_method: the method on a synthetic
# simulator, no DEM, seconds.
add_executable(test_gap_method test_gap_method.c)
target_include_directories(test_gap_method PRIVATE
  ${CMAKE_CURRENT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/core)
target_link_libraries(test_gap_method PRIVATE millsim_core ms_check)
add_test(NAME gap_method COMMAND test_gap_method)
set_tests_properties(gap_method PROPERTIES LABELS "gap;core" TIMEOUT 120)
