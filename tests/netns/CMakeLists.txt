# deploy/netns's multi-host tests (issue 19): this build's coordinator, workers and CLI in
# network namespaces joined by a bridge (docs/RELIABILITY.md, "Across hosts"). One ctest test
# per case, each with a test bed of its own (prefix erpot<pid>), so ctest -j runs them side by
# side. Root only: where namespaces cannot be made the run exits 77 (skipped) saying why.
# /usr/bin/python3 first, as in tests/python: its dist-packages hold Debian's python3-pytest.
find_program(ERPO_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(ERPO_PYTHON3 python3)
if(NOT ERPO_PYTHON3)
  message(WARNING "python3 not found: the netns tests are not registered")
  return()
endif()

set(erpo_netns_cases
  "JobAcrossHostsBitIdentical=test_job_across_hosts_is_bit_identical_to_erpo_run"
  "PartitionsLoseNothing=test_partitions_lose_nothing_and_need_no_restart"
  "HalfOpenWorkerFoundByKeepalive=test_half_open_worker_is_found_by_keepalive"
  "WatchAcrossCoordinatorRestart=test_watch_follows_the_job_across_a_coordinator_restart")
foreach(case IN LISTS erpo_netns_cases)
  string(REPLACE "=" ";" parts "${case}")
  list(GET parts 0 name)
  list(GET parts 1 function)
  # Logs and state directories stay in build/tests/netns/NAME until the test runs again.
  add_test(NAME Netns.${name}
           COMMAND ${ERPO_PYTHON3} -m pytest -q -s -p no:cacheprovider
                   --basetemp=${CMAKE_CURRENT_BINARY_DIR}/${name}
                   ${CMAKE_CURRENT_SOURCE_DIR}/test_multihost.py::${function})
  set_tests_properties(Netns.${name} PROPERTIES
    ENVIRONMENT "ERPO_COORDINATOR_BIN=$<TARGET_FILE:erpo-coordinator>;ERPO_WORKER_BIN=$<TARGET_FILE:erpo-worker>;ERPO_CLI_BIN=$<TARGET_FILE:erpo>;PYTHONDONTWRITEBYTECODE=1"
    SKIP_RETURN_CODE 77
    LABELS "integration;netns"
    TIMEOUT 120)
endforeach()
