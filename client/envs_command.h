#ifndef ERPO_CLIENT_ENVS_COMMAND_H_
#define ERPO_CLIENT_ENVS_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace erpo::client {

// `erpo envs`: the environment catalogue, offline (no coordinator needed). Returns the exit code.
int RunEnvsCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_ENVS_COMMAND_H_
