# erpo-soak: a long run of a real cluster under random worker kills (soak_main.cc). The long
# form is `tests/soak/soak` (docs/RELIABILITY.md); ctest runs a short one (label soak).
add_executable(erpo-soak soak_main.cc)
target_link_libraries(erpo-soak PRIVATE erpo_integration_cluster absl::status absl::statusor absl::strings
                      absl::str_format absl::time)
add_test(NAME Soak.Short
         COMMAND erpo-soak --jobs 6 --workers 2 --seconds 35 --kill-every 3 --seed 1)
set_tests_properties(Soak.Short PROPERTIES TIMEOUT 180 LABELS soak)
