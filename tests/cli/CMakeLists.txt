# Tests of the codec (JSON <-> core structs) and of the `millsim` command.
add_executable(test_codec test_codec.c)
target_link_libraries(test_codec PRIVATE millsim_codec ms_check)
add_test(NAME cli_codec COMMAND test_codec)
set_tests_properties(cli_codec PROPERTIES LABELS "cli" TIMEOUT 60)

# json_same A B: the two result files are equal once "performance" is
# dropped (the determinism check; no python needed on the test machine).
add_executable(json_same json_same.c)
target_link_libraries(json_same PRIVATE millsim_codec)

if(TARGET millsim)
  add_test(NAME cli_args
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_args.sh
            $<TARGET_FILE:millsim>)
  set_tests_properties(cli_args PROPERTIES LABELS "cli" TIMEOUT 120)

  add_test(NAME cli_determinism
    COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/test_determinism.sh
            $<TARGET_FILE:millsim> $<TARGET_FILE:json_same>)
  set_tests_properties(cli_determinism PROPERTIES LABELS "cli" TIMEOUT 300)
endif()

# millsim run --frames: the written VTK files parsed back with the python3
# standard library and checked against the state and the result; then one
# media and one jar file read with VTK's own reader (python3-vtk9; exit 77
# = skipped when it is missing, a failure when MS_REQUIRE_VTK=1).
find_program(MS_PYTHON3_CLI NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(TARGET millsim AND MS_PYTHON3_CLI)
  add_test(NAME cli_frames
    COMMAND ${MS_PYTHON3_CLI} ${CMAKE_CURRENT_SOURCE_DIR}/test_frames.py
            $<TARGET_FILE:millsim>)
  set_tests_properties(cli_frames PROPERTIES LABELS "cli" TIMEOUT 300)
  add_test(NAME cli_frames_vtk
    COMMAND ${MS_PYTHON3_CLI} ${CMAKE_CURRENT_SOURCE_DIR}/test_frames.py
            $<TARGET_FILE:millsim> --vtk)
  set_tests_properties(cli_frames_vtk PROPERTIES LABELS "cli" TIMEOUT 300
                       SKIP_RETURN_CODE 77)
  # scripts/render_frame.py (the picture of docs/frames.md) on written
  # frames: VTK's readers and renderer under a private Xvfb (python3-vtk9,
  # xvfb; 77 = skipped when missing, a failure when MS_REQUIRE_VTK=1).
  add_test(NAME cli_frame_render
    COMMAND ${MS_PYTHON3_CLI} ${CMAKE_CURRENT_SOURCE_DIR}/test_frame_render.py
            $<TARGET_FILE:millsim> ${PROJECT_SOURCE_DIR}/scripts/render_frame.py)
  set_tests_properties(cli_frame_render PROPERTIES LABELS "cli" TIMEOUT 300
                       SKIP_RETURN_CODE 77)
  # millsim run --collisions: the CSV read back and summed against the
  # --json result of the same run (docs/collisions.md).
  add_test(NAME cli_collisions
    COMMAND ${MS_PYTHON3_CLI} ${CMAKE_CURRENT_SOURCE_DIR}/test_collisions.py
            $<TARGET_FILE:millsim>)
  set_tests_properties(cli_collisions PROPERTIES LABELS "cli" TIMEOUT 300)
  # millsim run --mesh FILE (docs/meshes.md): the three formats, the id,
  # the errors.
  add_test(NAME cli_mesh
    COMMAND ${MS_PYTHON3_CLI} ${CMAKE_CURRENT_SOURCE_DIR}/test_mesh_cli.py
            $<TARGET_FILE:millsim>)
  set_tests_properties(cli_mesh PROPERTIES LABELS "cli" TIMEOUT 300)
  # scripts/mesh_gen.py cad: a filleted, seamed 1e5-triangle Emax jar
  # against the analytic stadium (docs/meshes.md#a-cad-like-jar).
  add_test(NAME cli_mesh_cad
    COMMAND ${MS_PYTHON3_CLI} ${CMAKE_CURRENT_SOURCE_DIR}/test_mesh_cad.py
            $<TARGET_FILE:millsim>)
  set_tests_properties(cli_mesh_cad PROPERTIES LABELS "cli" TIMEOUT 600)
  # chamber.contacts "per_triangle" against "merged" in a fine Emax jar
  # (docs/validation.md#collision-frequency-in-a-meshed-jar).
  add_test(NAME cli_mesh_contacts
    COMMAND ${MS_PYTHON3_CLI} ${CMAKE_CURRENT_SOURCE_DIR}/test_mesh_contacts.py
            $<TARGET_FILE:millsim>)
  set_tests_properties(cli_mesh_contacts PROPERTIES LABELS "cli" TIMEOUT 300)
endif()
