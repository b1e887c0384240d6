#ifndef ERPO_CLIENT_RUN_COMMAND_H_
#define ERPO_CLIENT_RUN_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>


namespace erpo::client {

// `erpo run`: an ERPO adaptation in this process. Returns the exit code.
int RunRunCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_RUN_COMMAND_H_
