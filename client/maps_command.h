#ifndef ERPO_CLIENT_MAPS_COMMAND_H_
#define ERPO_CLIENT_MAPS_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace erpo::client {

// `erpo maps`: writes held-out random base maps and their shifted levels as spec files
// (envs/random_maps.h), one pair per seed, and prints for each the base optimum's exact return
// on both maps. Offline. Returns the exit code.
int RunMapsCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_MAPS_COMMAND_H_
