#ifndef ERPO_CLIENT_COMPARE_COMMAND_H_
#define ERPO_CLIENT_COMPARE_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace erpo::client {

// `erpo compare`: ERPO against baselines and planners on catalogue levels over seeds, in this
// process, on all cores (experiments/comparison.h runs one). Prints summary tables of env steps to
// reach 95% and 99% of the optimum. `err_is_terminal` turns on the redrawn progress bar (the
// caller passes isatty(2); tests pass false). Returns the exit code.
int RunCompareCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                      bool err_is_terminal = false);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_COMPARE_COMMAND_H_
