#ifndef ERPO_CLIENT_DASHBOARD_DASHBOARD_COMMAND_H_
#define ERPO_CLIENT_DASHBOARD_DASHBOARD_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

#include "proto/channel.h"

namespace erpo::client {

// `erpo dashboard`: serves the web page over the coordinator's client API (DashboardServer)
// until SIGINT or SIGTERM. Its first line of `out` is "erpo dashboard listening on
// http://HOST:PORT/". Returns the exit code (client/exit_codes.h).
int RunDashboardCommand(const wire::ChannelOptions& coordinator,
                        const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_DASHBOARD_DASHBOARD_COMMAND_H_
