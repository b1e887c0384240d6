# tools/plot_curves.py, run by Debian's python3: deploy/setup.sh installs python3-matplotlib for
# it, and a python3 earlier on PATH (pyenv, a venv) may not have matplotlib.
find_program(ERPO_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT ERPO_PYTHON3)
  find_program(ERPO_PYTHON3 NAMES python3 REQUIRED)
endif()
add_test(NAME plot_curves_test
         COMMAND ${ERPO_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/plot_curves_test.py)
# A few seconds (matplotlib's import is most of it); the timeout is for a loaded machine.
set_tests_properties(plot_curves_test PROPERTIES TIMEOUT 60 LABELS tools)
