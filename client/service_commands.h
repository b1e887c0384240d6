#ifndef ERPO_CLIENT_SERVICE_COMMANDS_H_
#define ERPO_CLIENT_SERVICE_COMMANDS_H_

// The commands that talk to a coordinator's client API: submit, status, list, watch, cancel,
// policy. Each returns the process exit code (client/exit_codes.h).

#include <ostream>
#include <string>
#include <vector>

#include "proto/channel.h"

namespace erpo::client {

// `coordinator`: its address, TLS files and token file. `args` are the command's own arguments (after its name).
int RunServiceCommand(const std::string& command, const wire::ChannelOptions& coordinator,
                      const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                      bool stdout_is_terminal);

// Whether `command` is one of the service commands.
bool IsServiceCommand(const std::string& command);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_SERVICE_COMMANDS_H_
