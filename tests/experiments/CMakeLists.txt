# Tests of the experiments component: domain randomisation
# (experiments_tests), the baselines (baselines/), the plotting script and experiments/results.
add_executable(experiments_tests domain_randomisation_test.cc)
target_link_libraries(experiments_tests PRIVATE erpo::experiments erpo::envs nlohmann_json::nlohmann_json
                      GTest::gtest_main GTest::gmock)
gtest_discover_tests(experiments_tests DISCOVERY_TIMEOUT 60)
add_subdirectory(baselines)

# experiments/plot_curves.py, run by Debian's python3: deploy/setup.sh installs python3-matplotlib for
# it, and a python3 earlier on PATH (pyenv, a venv) may not have matplotlib.
find_program(ERPO_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT ERPO_PYTHON3)
  find_program(ERPO_PYTHON3 NAMES python3 REQUIRED)
endif()
add_test(NAME plot_curves_test
         COMMAND ${ERPO_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/plot_curves_test.py)
# A few seconds (matplotlib's import is most of it); the timeout is for a loaded machine.
set_tests_properties(plot_curves_test PROPERTIES TIMEOUT 60 LABELS tools)

# experiments/results' short form, end to end on the erpo of this build: a one-level sweep, its
# figures, the maps, one held-out random map and RESULTS.md, into the build tree; then checks
# what it wrote (11 runs: the 9 learners, erpo-mc among them, and the 2 planners).
add_test(NAME results_quick_test
         COMMAND bash -c "set -e; out=$1/results-quick; rm -rf \"$out\"; \"$2\"/experiments/results --quick --no-build --out \"$out\"; \
grep -q '| cliffwalking/level1 | erpo |' \"$out\"/RESULTS.md; \
grep -q 'results/curves/cliffwalking-level1.svg' \"$out\"/RESULTS.md; \
test -s \"$out\"/results/curves/cliffwalking-level1.svg; test -s \"$out\"/results/maps/cliffwalking-base.svg; \
grep -q '| default | 8 x 8 | 1 |' \"$out\"/RESULTS.md; grep -q '| mc | 8 x 8 | 1 |' \"$out\"/RESULTS.md; \
test $(wc -l < \"$out\"/sweep.jsonl) -eq 11"
                 _ ${CMAKE_CURRENT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(results_quick_test PROPERTIES TIMEOUT 300 LABELS tools
                     ENVIRONMENT "ERPO_BUILD_DIR=${CMAKE_BINARY_DIR}")
