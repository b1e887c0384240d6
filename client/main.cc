// erpo: the command-line client. Parses the command name and hands the rest to its command.
#include <unistd.h>

#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "client/compare_command.h"
#include "client/envs_command.h"
#include "client/exit_codes.h"
#include "client/render_command.h"
#include "client/run_command.h"
#include "client/service_commands.h"

namespace {

constexpr char kHelp[] =
    "Usage: erpo [--coordinator HOST:PORT] <command> [flags]\n"
    "\n"
    "Adapts tabular reinforcement-learning policies after the environment shifts (ERPO).\n"
    "\n"
    "Commands:\n"
    "  envs     list the built-in environment catalogue with exact optima (offline)\n"
    "  run      adapt a policy to a shifted environment with ERPO, in this process\n"
    "  compare  ERPO against baselines on catalogue levels over seeds (env steps to 95%/99%)\n"
    "  render   draw a map with a policy's greedy action in each cell, and its exact return\n"
    "\n"
    "Commands that talk to a coordinator (--coordinator, or $ERPO_COORDINATOR; default\n"
    "127.0.0.1:7431):\n"
    "  submit   submit an adaptation job (erpo run's job flags); --wait follows it\n"
    "  status   a job's state, iteration and optimality\n"
    "  list     all jobs\n"
    "  watch    follow a job's progress until it ends\n"
    "  cancel   cancel a job\n"
    "  policy   policy get JOB_ID: fetch a job's policy as json, csv or npy\n"
    "\n"
    "Run 'erpo <command> --help' for a command's flags.\n";

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    std::cout << kHelp;
    return args.empty() ? erpo::client::kExitUsage : erpo::client::kExitOk;
  }
  const char* from_env = std::getenv("ERPO_COORDINATOR");
  std::string coordinator = from_env != nullptr && *from_env != '\0' ? from_env : "127.0.0.1:7431";
  while (!args.empty() && (args[0] == "--coordinator" || args[0].rfind("--coordinator=", 0) == 0)) {
    if (args[0] == "--coordinator") {
      if (args.size() < 2) {
        std::cerr << "erpo: --coordinator needs HOST:PORT\n";
        return erpo::client::kExitUsage;
      }
      coordinator = args[1];
      args.erase(args.begin(), args.begin() + 2);
    } else {
      coordinator = args[0].substr(std::string("--coordinator=").size());
      args.erase(args.begin());
    }
  }
  if (args.empty()) {
    std::cerr << kHelp;
    return erpo::client::kExitUsage;
  }
  const std::string command = args[0];
  args.erase(args.begin());
  if (erpo::client::IsServiceCommand(command)) {
    return erpo::client::RunServiceCommand(command, coordinator, args, std::cout, std::cerr,
                                           isatty(STDOUT_FILENO) != 0);
  }
  if (command == "envs") return erpo::client::RunEnvsCommand(args, std::cout, std::cerr);
  if (command == "run") return erpo::client::RunRunCommand(args, std::cout, std::cerr);
  if (command == "compare") return erpo::client::RunCompareCommand(args, std::cout, std::cerr);
  if (command == "render") {
    return erpo::client::RunRenderCommand(args, std::cout, std::cerr, isatty(STDOUT_FILENO) != 0);
  }
  std::cerr << "erpo: unknown command '" << command << "'; commands: envs, run, compare, render, submit, status, list, watch, cancel, policy (see erpo --help)\n";
  return erpo::client::kExitUsage;
}
