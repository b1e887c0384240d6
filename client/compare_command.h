#ifndef ERPO_CLIENT_COMPARE_COMMAND_H_
#define ERPO_CLIENT_COMPARE_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace erpo::client {

// `erpo compare`: ERPO against baselines on catalogue levels over seeds, in this process, on
// all cores. Prints a summary table of env steps to reach 95% and 99% of the optimum.
int RunCompareCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_COMPARE_COMMAND_H_
