#include "client/dashboard/dashboard_command.h"

#include <pthread.h>
#include <signal.h>

#include <atomic>
#include <thread>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "base/command_line.h"
#include "client/dashboard/dashboard_server.h"
#include "client/exit_codes.h"

namespace erpo::client {
namespace {

const std::vector<base::FlagSpec>& DashboardFlags() {
  static const auto* flags = new std::vector<base::FlagSpec>{
      {"listen", "HOST:PORT",
       "where to serve the page (default 127.0.0.1:8431; port 0 picks a free one);\n"
       "whoever reaches it acts with the dashboard's coordinator token"},
      {"poll-interval", "SECONDS",
       "how often every job is listed (default 2; running jobs also update live)"},
      {"max-watched", "N",
       "follow at most N running jobs live, each holding a coordinator thread\n"
       "(default 32; the rest update with each listing)"},
      {"help", "", "show this help"},
  };
  return *flags;
}

constexpr char kUsage[] =
    "erpo [--coordinator HOST:PORT ...] dashboard [--listen HOST:PORT] [--poll-interval SECONDS]\n"
    "       [--max-watched N]";
constexpr char kSummary[] =
    "Serves a web page over the coordinator's client API: the jobs (live), one job's spec,\n"
    "parameters, learning curve, map with its greedy actions and policy downloads, the cluster's\n"
    "counters, and a form to submit and cancel jobs. Stops on Ctrl-C or SIGTERM.\n"
    "The coordinator, token and TLS are erpo's global options. docs/DASHBOARD.md has the API.";

// "HOST:PORT" or "[V6]:PORT" into the host httplib binds and the port.
bool SplitListen(const std::string& listen, std::string* host, int* port) {
  const size_t colon = listen.rfind(':');
  if (colon == std::string::npos || colon == 0) return false;
  *host = listen.substr(0, colon);
  if (host->size() > 2 && host->front() == '[' && host->back() == ']')
    *host = host->substr(1, host->size() - 2);
  return absl::SimpleAtoi(listen.substr(colon + 1), port) && *port >= 0 && *port <= 65535;
}

}  // namespace

int RunDashboardCommand(const wire::ChannelOptions& coordinator,
                        const std::vector<std::string>& args, std::ostream& out,
                        std::ostream& err) {
  auto line = base::CommandLine::Parse("dashboard", args, DashboardFlags());
  if (!line.ok()) {
    err << "erpo dashboard: " << line.status().message() << "\n";
    return kExitUsage;
  }
  if (line->Has("help")) {
    out << base::FormatHelp(kUsage, kSummary, DashboardFlags());
    return kExitOk;
  }
  auto usage_error = [&](const std::string& message) {
    err << "erpo dashboard: " << message << " (see erpo dashboard --help)\n";
    return kExitUsage;
  };
  if (!line->positional().empty())
    return usage_error("unexpected argument '" + line->positional()[0] + "'");
  dashboard::DashboardServer::Options options;
  const std::string listen = line->Get("listen").value_or("127.0.0.1:8431");
  if (!SplitListen(listen, &options.host, &options.port)) {
    return usage_error("--listen must be HOST:PORT with a port in [0, 65535]; got '" + listen +
                       "'");
  }
  if (auto text = line->Get("poll-interval")) {
    double seconds = 0;
    if (!absl::SimpleAtod(*text, &seconds) || !(seconds >= 0.1) || seconds > 3600) {
      return usage_error("--poll-interval must be a number of seconds in [0.1, 3600]; got '" +
                         *text + "'");
    }
    options.board.poll_interval = absl::Seconds(seconds);
  }
  if (auto text = line->Get("max-watched")) {
    if (!absl::SimpleAtoi(*text, &options.board.max_watched_jobs) ||
        options.board.max_watched_jobs < 0 || options.board.max_watched_jobs > 1000) {
      return usage_error("--max-watched must be an integer in [0, 1000]; got '" + *text + "'");
    }
  }

  // SIGINT and SIGTERM go to one thread of ours, blocked everywhere else (the threads started
  // from here on inherit the mask), so the stop runs outside a signal handler.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGINT);
  sigaddset(&stop_signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  auto client = dashboard::CoordinatorClient::Create(coordinator);
  if (!client.ok()) {
    err << "erpo dashboard: " << client.status().message() << "\n";
    return kExitUsage;
  }
  auto server = dashboard::DashboardServer::Create(*std::move(client), options);
  if (!server.ok()) {
    err << "erpo dashboard: " << server.status().message() << "\n";
    return kExitFailure;
  }
  const bool ipv6 = options.host.find(':') != std::string::npos;
  out << "erpo dashboard listening on http://" << (ipv6 ? "[" + options.host + "]" : options.host)
      << ":" << (*server)->port() << "/\n"
      << "coordinator " << coordinator.address << "; Ctrl-C stops\n"
      << std::flush;

  std::atomic<bool> served{false};
  std::thread stopper([&] {
    int signal = 0;
    sigwait(&stop_signals, &signal);
    if (!served) (*server)->Stop();
  });
  (*server)->Run();
  served = true;
  // Wakes the stopper if no signal came (the server stopped by itself).
  pthread_kill(stopper.native_handle(), SIGTERM);
  stopper.join();
  return kExitOk;
}

}  // namespace erpo::client
