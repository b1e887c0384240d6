# erpo dashboard's browser tests (issue 20): registered here.
# tests/dashboard/browser_test.py drives the page in Debian's headless Chromium (Selenium and
# ChromeDriver, python3-selenium and chromium-driver) against a real local cluster of this
# build's binaries; it skips (exit 77) with the reason where Chromium, ChromeDriver or Selenium
# is missing. Screenshots of each view go to this directory's output/.
# Debian's python3-selenium lives in /usr/bin/python3's dist-packages, so that interpreter
# comes first (a pyenv or venv python3 earlier on PATH would lack it).
find_program(ERPO_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(ERPO_PYTHON3 python3 DOC "Python 3 with python3-selenium")
if(NOT ERPO_PYTHON3)
  message(WARNING "python3 not found: dashboard_browser_test is not registered")
  return()
endif()

add_test(NAME dashboard_browser_test COMMAND ${ERPO_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/browser_test.py)
set_tests_properties(dashboard_browser_test PROPERTIES
  ENVIRONMENT "ERPO_COORDINATOR_BINARY=$<TARGET_FILE:erpo-coordinator>;ERPO_WORKER_BINARY=$<TARGET_FILE:erpo-worker>;ERPO_CLI_BINARY=$<TARGET_FILE:erpo>;ERPO_DASHBOARD_TEST_OUT=${CMAKE_CURRENT_BINARY_DIR}/output;PYTHONDONTWRITEBYTECODE=1"
  SKIP_RETURN_CODE 77
  LABELS "integration;browser"
  TIMEOUT 120)
