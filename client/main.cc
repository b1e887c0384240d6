// erpo: the command-line client. Parses the command name and hands the rest to its command.
#include <iostream>
#include <string>
#include <vector>

#include "client/compare_command.h"
#include "client/envs_command.h"
#include "client/exit_codes.h"
#include "client/run_command.h"

namespace {

constexpr char kHelp[] =
    "Usage: erpo <command> [flags]\n"
    "\n"
    "Adapts tabular reinforcement-learning policies after the environment shifts (ERPO).\n"
    "\n"
    "Commands:\n"
    "  envs     list the built-in environment catalogue with exact optima (offline)\n"
    "  run      adapt a policy to a shifted environment with ERPO, in this process\n"
    "  compare  ERPO against baselines on catalogue levels over seeds (env steps to 95%/99%)\n"
    "\n"
    "Run 'erpo <command> --help' for a command's flags.\n";

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    std::cout << kHelp;
    return args.empty() ? erpo::client::kExitUsage : erpo::client::kExitOk;
  }
  const std::string command = args[0];
  args.erase(args.begin());
  if (command == "envs") return erpo::client::RunEnvsCommand(args, std::cout, std::cerr);
  if (command == "run") return erpo::client::RunRunCommand(args, std::cout, std::cerr);
  if (command == "compare") return erpo::client::RunCompareCommand(args, std::cout, std::cerr);
  std::cerr << "erpo: unknown command '" << command << "'; commands: envs, run, compare (see erpo --help)\n";
  return erpo::client::kExitUsage;
}
