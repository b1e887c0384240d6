// erpo: the command-line client. Parses the command name and hands the rest to its command.
#include <unistd.h>

#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "base/batch_memory.h"
#include "client/compare_command.h"
#include "client/dashboard/dashboard_command.h"
#include "client/envs_command.h"
#include "client/exit_codes.h"
#include "client/maps_command.h"
#include "client/render_command.h"
#include "client/run_command.h"
#include "client/service_commands.h"

namespace {

constexpr char kHelp[] =
    "Usage: erpo [--coordinator HOST:PORT] [--token-file F] [--tls-ca F [--tls-cert F --tls-key F]]\n"
    "            <command> [flags]\n"
    "\n"
    "Adapts tabular reinforcement-learning policies after the environment shifts (ERPO).\n"
    "\n"
    "Commands:\n"
    "  envs     list the built-in environment catalogue with exact optima (offline)\n"
    "  run      adapt a policy to a shifted environment with ERPO, in this process\n"
    "  compare  ERPO against PPO, A2C, DQN (also warm-started), PPO-DR, A* and IDA* over seeds\n"
    "  render   draw a map with a policy's greedy action in each cell, and its exact return\n"
    "  maps     write held-out random maps and their shifted levels as spec files (offline)\n"
    "\n"
    "Commands that talk to a coordinator (--coordinator, or $ERPO_COORDINATOR; default\n"
    "127.0.0.1:7431; a bearer token from --token-file or $ERPO_TOKEN_FILE; TLS with --tls-ca or\n"
    "$ERPO_TLS_CA, and a client certificate with --tls-cert/--tls-key for mutual TLS):\n"
    "  submit   submit an adaptation job (erpo run's job flags); --wait follows it\n"
    "  status   a job's state, iteration and optimality\n"
    "  list     all jobs\n"
    "  watch    follow a job's progress until it ends\n"
    "  cancel   cancel a job\n"
    "  policy   policy get JOB_ID: fetch a job's policy as json, csv or npy\n"
    "  dashboard  serve a web page to submit, follow, inspect and download jobs (--listen HOST:PORT)\n"
    "\n"
    "Run 'erpo <command> --help' for a command's flags.\n";

}  // namespace

int main(int argc, char** argv) {
  erpo::base::KeepBatchMemoryForReuse();
  std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty() || args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    std::cout << kHelp;
    return args.empty() ? erpo::client::kExitUsage : erpo::client::kExitOk;
  }
  // Where the coordinator is and how to reach it: global flags before the command, else the
  // environment, else 127.0.0.1:7431 in plaintext without a token.
  auto from_env = [](const char* name) {
    const char* v = std::getenv(name);
    return std::string(v != nullptr ? v : "");
  };
  erpo::wire::ChannelOptions coordinator{from_env("ERPO_COORDINATOR"), from_env("ERPO_TOKEN_FILE"),
                                         from_env("ERPO_TLS_CA"), from_env("ERPO_TLS_CERT"),
                                         from_env("ERPO_TLS_KEY")};
  if (coordinator.address.empty()) coordinator.address = "127.0.0.1:7431";
  const std::vector<std::pair<std::string, std::string*>> global_flags = {
      {"--coordinator", &coordinator.address}, {"--token-file", &coordinator.token_file},
      {"--tls-ca", &coordinator.tls_ca},       {"--tls-cert", &coordinator.tls_cert},
      {"--tls-key", &coordinator.tls_key}};
  while (!args.empty() && args[0].rfind("--", 0) == 0 && args[0] != "--help") {
    std::string* target = nullptr;
    std::string value;
    for (const auto& [name, field] : global_flags) {
      if (args[0] == name) {
        if (args.size() < 2) {
          std::cerr << "erpo: " << name << " needs a value\n";
          return erpo::client::kExitUsage;
        }
        target = field;
        value = args[1];
        args.erase(args.begin(), args.begin() + 2);
        break;
      }
      if (args[0].rfind(name + "=", 0) == 0) {
        target = field;
        value = args[0].substr(name.size() + 1);
        args.erase(args.begin());
        break;
      }
    }
    if (target == nullptr) {
      std::cerr << "erpo: unknown option '" << args[0]
                << "' before the command; global options: --coordinator, --token-file, --tls-ca, "
                   "--tls-cert, --tls-key (see erpo --help)\n";
      return erpo::client::kExitUsage;
    }
    *target = value;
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
  if (command == "dashboard") return erpo::client::RunDashboardCommand(coordinator, args, std::cout, std::cerr);
  if (command == "envs") return erpo::client::RunEnvsCommand(args, std::cout, std::cerr);
  if (command == "run") return erpo::client::RunRunCommand(args, std::cout, std::cerr);
  if (command == "compare") return erpo::client::RunCompareCommand(args, std::cout, std::cerr, isatty(STDERR_FILENO) != 0);
  if (command == "maps") return erpo::client::RunMapsCommand(args, std::cout, std::cerr);
  if (command == "render") {
    return erpo::client::RunRenderCommand(args, std::cout, std::cerr, isatty(STDOUT_FILENO) != 0);
  }
  std::cerr << "erpo: unknown command '" << command << "'; commands: envs, run, compare, render, maps, submit, status, list, watch, cancel, policy, dashboard (see erpo --help)\n";
  return erpo::client::kExitUsage;
}
