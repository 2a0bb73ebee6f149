# Browser tests of the dashboard (label: browser): Debian's chromium and
# chromium-driver driven by python3-selenium, which is a package of
# Debian's /usr/bin/python3 (not of another python3 on PATH). scripts/
# setup.sh installs all three; a missing one fails the test, never skips it.
find_program(MS_SYSTEM_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT MS_SYSTEM_PYTHON3)
  set(MS_SYSTEM_PYTHON3 /usr/bin/python3)
endif()
add_test(NAME browser_dashboard
         COMMAND ${MS_SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_dashboard.py
                 $<TARGET_FILE:millsimd> ${CMAKE_CURRENT_BINARY_DIR}/screenshots)
# One browser and a daemon with two workers: alone on the machine's two
# cores it takes about a minute and a half.
set_tests_properties(browser_dashboard PROPERTIES LABELS browser TIMEOUT 300
                     RUN_SERIAL TRUE)
if(MS_SANITIZE)
  set_tests_properties(browser_dashboard PROPERTIES ENVIRONMENT MS_SANITIZED=1)
endif()
# A diagnosis's size distributions (issue 22): four short DEM runs, then
# the page's psd and x50(t) charts read back against the API.
add_test(NAME browser_gap_size
         COMMAND ${MS_SYSTEM_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/test_dashboard_gap_size.py
                 $<TARGET_FILE:millsimd> ${CMAKE_CURRENT_BINARY_DIR}/screenshots)
set_tests_properties(browser_gap_size PROPERTIES LABELS browser TIMEOUT 300
                     RUN_SERIAL TRUE)
if(MS_SANITIZE)
  set_tests_properties(browser_gap_size PROPERTIES ENVIRONMENT MS_SANITIZED=1)
endif()
