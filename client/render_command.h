#ifndef ERPO_CLIENT_RENDER_COMMAND_H_
#define ERPO_CLIENT_RENDER_COMMAND_H_

#include <ostream>
#include <string>
#include <vector>

namespace erpo::client {

// `erpo render`: prints an environment's map with a policy's greedy action in each cell, and
// the policy's exact return and optimality, drawn by RenderGreedyMap (render_text.h) or
// RenderGreedyMapSvg (render_svg.h). `stdout_is_terminal` decides `--color auto` (the caller
// passes isatty(1); tests pass false). Returns the exit code.
int RunRenderCommand(const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                     bool stdout_is_terminal = false);

}  // namespace erpo::client

#endif  // ERPO_CLIENT_RENDER_COMMAND_H_
