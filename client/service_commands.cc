#include "client/service_commands.h"

#include <chrono>
#include <fstream>
#include <iterator>
#include <map>
#include <memory>
#include <optional>
#include <random>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "base/command_line.h"
#include "base/file_write.h"
#include "base/npy.h"
#include "base/sha256.h"
#include "client/exit_codes.h"
#include "client/job_labels.h"
#include "client/policy_files.h"
#include "envs/environment_loader.h"
#include "envs/table_environment.h"
#include "erpo/v1/jobs.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "nlohmann/json.hpp"
#include "proto/channel.h"
#include "proto/wire.h"

namespace erpo::client {
namespace {

using nlohmann::json;

const base::FlagSpec kHelpFlag{"help", "", "show this help"};
const base::FlagSpec kOutputFlag{"output", "text|json", "output format (default text)"};
const base::FlagSpec kReconnectFlag{"reconnect", "SECONDS",
                              "while following, keep trying this long to reach a coordinator that went away "
                              "(a restart), then go on where it was (default 60; 0: give up at once)"};

const std::vector<base::FlagSpec>& SubmitFlags() {
  static const auto* flags = new std::vector<base::FlagSpec>{
      {"env", "LEVEL|FILE", "target environment: a catalogue name or an environment spec file"},
      {"base", "LEVEL|FILE", "take pi_old as this environment's exact optimum"},
      {"base-policy", "FILE", "take pi_old from a policy file (.json, .csv or .npy)"},
      {"job", "FILE", "a JSON job file: {\"env\", \"base\" or \"base_policy\", \"preset\", \"seed\", \"set\": {k: v}}"},
      {"preset", "NAME", "parameter preset (as erpo run; default: default)"},
      {"seed", "N", "job seed (default 1): same spec and seed, same policy bit for bit"},
      {"set", "KEY=VALUE", "override a parameter, e.g. --set alpha=2", true},
      {"no-eval", "", "skip the per-iteration exact evaluation"},
      {"eval-every", "N|auto",
       "evaluate pi_train exactly every N-th iteration, or auto: within a budget of 10% of the sampling "
       "(default auto; the first and last always)"},
      {"wait", "", "wait for the job to end, showing progress, then print its result"},
      {"request-id", "ID",
       "name the submission (1-128 of A-Za-z0-9._:-): submitting again with it returns the same job "
       "(default: a fresh random one, used for this command's own retries)"},
      kReconnectFlag,
      kOutputFlag,
      kHelpFlag,
  };
  return *flags;
}

struct Connection {
  std::string address;
  wire::CoordinatorChannel channel;
  std::unique_ptr<v1::ErpoService::Stub> stub;
  // Every call carries the token, and most a deadline.
  void Prepare(grpc::ClientContext& context, std::optional<int> deadline_seconds = 10) const {
    channel.Prepare(context);
    if (deadline_seconds) {
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(*deadline_seconds));
    }
  }
};

// One clear line for the usual failures instead of gRPC's text.
std::string Describe(const grpc::Status& status, const std::string& address) {
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return absl::StrCat("cannot reach the coordinator at ", address,
                          " (is it running? deploy/local starts one; --coordinator or ERPO_COORDINATOR "
                          "names another)");
    default:
      return status.error_message();
  }
}

int ExitFor(const grpc::Status& status) {
  switch (status.error_code()) {
    case grpc::StatusCode::UNAVAILABLE:
    case grpc::StatusCode::DEADLINE_EXCEEDED: return kExitUnavailable;
    case grpc::StatusCode::INVALID_ARGUMENT: return kExitUsage;
    default: return kExitFailure;
  }
}

absl::StatusOr<Connection> Connect(const wire::ChannelOptions& options) {
  auto channel = wire::OpenChannel(options);
  if (!channel.ok()) return channel.status();
  Connection c;
  c.address = options.address;
  c.channel = *std::move(channel);
  c.stub = v1::ErpoService::NewStub(c.channel.channel);
  return c;
}

// submit --wait and watch: 0 when the job is done and learnt something, 5 when it learnt
// nothing (the warning says why), 4 when it failed or was cancelled.
int ExitFor(const v1::Job& job) {
  if (job.state() != v1::JOB_STATE_DONE) return kExitJobFailed;
  return job.last().nothing_learnt() ? kExitNothingLearnt : kExitOk;
}

json OptionalJson(bool has, double value) { return has ? json(value) : json(nullptr); }

json JobJson(const v1::Job& job) {
  const v1::IterationEvent& last = job.last();
  return json{{"job_id", job.job_id()},
              {"env", EnvLabel(job.spec().env())},
              {"state", StateName(job.state())},
              {"message", job.message()},
              {"iteration", job.iterations()},
              {"env_steps", job.total_env_steps()},
              {"return", OptionalJson(last.has_train_return(), last.train_return())},
              {"optimal_return", OptionalJson(job.has_optimal_return(), job.optimal_return())},
              {"optimality", OptionalJson(last.has_train_optimality(), last.train_optimality())},
              {"greedy_optimality", OptionalJson(last.has_greedy_optimality(), last.greedy_optimality())},
              {"evaluated_iteration",
               last.has_evaluated_iteration() ? json(last.evaluated_iteration()) : json(nullptr)},
              {"batch_return", job.iterations() > 0 ? json(last.mean_return()) : json(nullptr)},
              {"batch_return_ci95", job.iterations() > 0 ? json(last.mean_return_ci95()) : json(nullptr)},
              {"wall_seconds", last.wall_seconds()},
              {"params", job.params()},
              {"result", last.result().empty() ? json(nullptr) : json(last.result())},
              {"warning", last.warning().empty() ? json(nullptr) : json(last.warning())}};
}

// pi_train's exact optimality, with the iteration it is of when that is an earlier one; where
// there is none, the greedy policy's.
std::string OptimalityText(const v1::IterationEvent& e) {
  std::string text = e.has_train_optimality()    ? absl::StrFormat("%.4f", e.train_optimality())
                     : e.has_greedy_optimality() ? absl::StrFormat("%.4f greedy", e.greedy_optimality())
                                                 : std::string("-");
  if (e.has_evaluated_iteration() && e.evaluated_iteration() != e.iteration()) {
    absl::StrAppend(&text, " (of iteration ", e.evaluated_iteration(), ")");
  }
  return text;
}

// Table files to upload before submitting: digest -> their bytes.
using TableUploads = std::map<std::string, std::string>;

// A catalogue name, a spec file's text, or a table file's digest (its bytes into `uploads`).
// The file is checked here, so a bad one fails before anything is sent.
absl::Status EnvRefFrom(const std::string& name_or_file, v1::EnvironmentRef* ref, TableUploads* uploads) {
  std::string bytes;
  auto entry = envs::LoadEnvironmentEntry(name_or_file, &bytes);
  if (!entry.ok()) return entry.status();
  if (entry->name == name_or_file && envs::FindCatalogueEntry(name_or_file).ok()) {
    ref->set_catalogue_name(name_or_file);
    return absl::OkStatus();
  }
  if (entry->spec.family == envs::Family::kTable) {
    if (auto mdp = envs::CompileTable(*entry->spec.table); !mdp.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(name_or_file, ": ", mdp.status().message()));
    }
    const std::string digest = base::Sha256Digest(bytes);
    ref->set_upload_digest(digest);
    (*uploads)[digest] = std::move(bytes);
    return absl::OkStatus();
  }
  ref->set_spec_text(std::move(bytes));
  return absl::OkStatus();
}

// Uploads one table file (resuming a partial upload, skipping a stored one), with progress on
// `err` for large files.
grpc::Status Upload(const Connection& c, const std::string& digest, const std::string& bytes, std::ostream& err) {
  constexpr size_t kChunk = size_t{1} << 20;
  int64_t offset = 0;
  {
    grpc::ClientContext context;
    c.Prepare(context);
    v1::GetUploadRequest request;
    request.set_digest(digest);
    v1::GetUploadResponse response;
    const grpc::Status status = c.stub->GetUpload(&context, request, &response);
    if (status.ok() && response.complete()) return grpc::Status::OK;
    if (status.ok()) offset = response.received_bytes();
    else if (status.error_code() != grpc::StatusCode::NOT_FOUND) return status;
  }
  grpc::ClientContext context;
  // A minute, and a minute for each 100 MB: a deadline, but not one a large table can hit.
  c.Prepare(context, 60 + static_cast<int>(bytes.size() / 100'000'000) * 60);
  v1::UploadEnvironmentResponse response;
  auto writer = c.stub->UploadEnvironment(&context, &response);
  v1::UploadEnvironmentChunk chunk;
  chunk.set_digest(digest);
  chunk.set_total_bytes(static_cast<int64_t>(bytes.size()));
  const bool report = bytes.size() > (size_t{64} << 20);
  // At least one chunk: an upload whose bytes are all in but not yet checked (the coordinator
  // stopped in between) completes with an empty one.
  for (size_t at = static_cast<size_t>(offset); at < bytes.size() || at == static_cast<size_t>(offset); at += kChunk) {
    chunk.set_offset(static_cast<int64_t>(at));
    chunk.set_data(bytes.substr(at, kChunk));
    if (!writer->Write(chunk)) break;  // Finish says why
    if (report && (at / kChunk) % 64 == 0) {
      err << absl::StrFormat("erpo submit: uploading %s: %.0f of %.0f MB\n", digest.substr(0, 19),
                             static_cast<double>(at) / 1e6, static_cast<double>(bytes.size()) / 1e6);
    }
  }
  writer->WritesDone();
  return writer->Finish();
}

// The spec from flags, or from a job file whose keys mirror them.
absl::StatusOr<v1::JobSpec> SpecFrom(const base::CommandLine& line, TableUploads* uploads) {
  std::optional<std::string> env = line.Get("env"), base = line.Get("base"),
                             base_policy = line.Get("base-policy"), preset = line.Get("preset"),
                             seed = line.Get("seed"), eval_every = line.Get("eval-every");
  std::vector<std::string> settings = line.GetAll("set");
  if (auto file = line.Get("job")) {
    std::ifstream in(*file);
    if (!in) return absl::InvalidArgumentError(absl::StrCat("--job: cannot read '", *file, "'"));
    const json j = json::parse(in, nullptr, false);
    if (j.is_discarded() || !j.is_object()) return absl::InvalidArgumentError(absl::StrCat("--job: '", *file, "' is not a JSON object"));
    for (const auto& [key, value] : j.items()) {
      if (key == "env" && value.is_string()) env = env.value_or(value.get<std::string>());
      else if (key == "base" && value.is_string()) base = base.value_or(value.get<std::string>());
      else if (key == "base_policy" && value.is_string()) base_policy = base_policy.value_or(value.get<std::string>());
      else if (key == "preset" && value.is_string()) preset = preset.value_or(value.get<std::string>());
      else if (key == "seed" && value.is_number_unsigned()) seed = seed.value_or(absl::StrCat(value.get<uint64_t>()));
      else if (key == "eval_every" && (value.is_number_unsigned() || value == "auto")) {
        eval_every = eval_every.value_or(value.is_string() ? value.get<std::string>() : value.dump());
      } else if (key == "set" && value.is_object()) {
        for (const auto& [k, v] : value.items()) {
          settings.insert(settings.begin(), absl::StrCat(k, "=", v.is_string() ? v.get<std::string>() : v.dump()));
        }
      } else {
        return absl::InvalidArgumentError(absl::StrCat(
            "--job: unknown or mistyped key '", key,
            "'; keys: env, base, base_policy (strings), preset (string), seed (integer), eval_every (integer or "
            "\"auto\"), set (object)"));
      }
    }
  }
  if (!env) return absl::InvalidArgumentError("--env is required (a catalogue name or a spec file)");
  if (base.has_value() == base_policy.has_value()) {
    return absl::InvalidArgumentError("give exactly one of --base LEVEL and --base-policy FILE");
  }
  v1::JobSpec spec;
  if (absl::Status st = EnvRefFrom(*env, spec.mutable_env(), uploads); !st.ok()) return st;
  if (base) {
    if (absl::Status st = EnvRefFrom(*base, spec.mutable_base_env(), uploads); !st.ok()) return st;
  } else {
    auto policy = ReadPolicyFile(*base_policy);
    if (!policy.ok()) return policy.status();
    wire::ToProto(*policy, spec.mutable_base_policy());
  }
  spec.set_preset(preset.value_or("default"));
  if (seed) {
    uint64_t value = 0;
    if (!absl::SimpleAtoi(*seed, &value) || value == 0) {
      return absl::InvalidArgumentError(absl::StrCat("--seed must be a positive integer; got '", *seed, "'"));
    }
    spec.set_seed(value);
  }
  for (const std::string& s : settings) {
    const size_t eq = s.find('=');
    if (eq == std::string::npos) return absl::InvalidArgumentError(absl::StrCat("--set needs KEY=VALUE; got '", s, "'"));
    (*spec.mutable_params())[s.substr(0, eq)] = s.substr(eq + 1);
  }
  spec.set_evaluate(!line.Has("no-eval"));
  if (eval_every && *eval_every != "auto") {
    int64_t every = 0;
    if (!absl::SimpleAtoi(*eval_every, &every) || every < 1 || every > 1'000'000'000) {
      return absl::InvalidArgumentError(
          absl::StrCat("--eval-every must be auto or an iteration count in [1, 1e9]; got '", *eval_every, "'"));
    }
    spec.set_eval_every(every);
  }
  return spec;
}

// One iteration's progress: a JSON line, or a text line (redrawn in place when `live`).
void PrintIteration(const std::string& job_id, const v1::IterationEvent& e, int64_t max_iterations, bool json_lines,
                    bool live, std::ostream& out) {
  if (json_lines) {
    out << json{{"type", "iteration"},
                {"job_id", job_id},
                {"iteration", e.iteration()},
                {"w", e.w()},
                {"batch_return", e.mean_return()},
                {"batch_return_ci95", e.mean_return_ci95()},
                {"optimality", OptionalJson(e.has_train_optimality(), e.train_optimality())},
                {"greedy_optimality", OptionalJson(e.has_greedy_optimality(), e.greedy_optimality())},
                {"evaluated_iteration", e.has_evaluated_iteration() ? json(e.evaluated_iteration()) : json(nullptr)},
                {"env_steps", e.total_env_steps()},
                {"wall_seconds", e.wall_seconds()}}
               .dump()
        << "\n";
    return;
  }
  const double rate = e.wall_seconds() > 0 ? static_cast<double>(e.total_env_steps()) / e.wall_seconds() : 0.0;
  const double per_iteration = e.wall_seconds() / static_cast<double>(e.iteration() + 1);
  const double eta = per_iteration * static_cast<double>(std::max<int64_t>(0, max_iterations - e.iteration() - 1));
  const std::string text = absl::StrFormat(
      "iteration %5d  w %.3f  return %10.2f +- %.2f  optimality %s  %.3g steps/s  ETA <= %.0f s",
      e.iteration(), e.w(), e.mean_return(), e.mean_return_ci95(), OptimalityText(e), rate, eta);
  if (live) {
    out << "\r" << text << "\033[K" << std::flush;
  } else {
    out << text << "\n";
  }
}

// Streams the job's iterations, printing progress; returns the final job, or the error. When
// a coordinator it has reached goes away (UNAVAILABLE) it keeps trying for `reconnect`, telling
// `notices`, and resumes after the last iteration printed: a restarted coordinator has them
// all. One never reached is an error at once.
grpc::Status Follow(Connection& c, const std::string& job_id, bool json_lines, bool live, std::ostream& out,
                    std::ostream& notices, absl::Duration reconnect, v1::Job* final_job) {
  int64_t max_iterations = 0;
  bool reached = false;
  {
    grpc::ClientContext get_context;
    c.Prepare(get_context);
    v1::GetJobRequest get;
    get.set_job_id(job_id);
    v1::Job job;
    reached = c.stub->GetJob(&get_context, get, &job).ok();
    if (reached) max_iterations = job.max_iterations();
  }
  int64_t next_iteration = 0;
  std::optional<absl::Time> give_up;  // set while the coordinator is unreachable
  while (true) {
    grpc::ClientContext context;
    c.Prepare(context, std::nullopt);  // a watch lasts as long as the job
    v1::WatchJobRequest request;
    request.set_job_id(job_id);
    request.set_from_iteration(next_iteration);
    auto reader = c.stub->WatchJob(&context, request);
    v1::JobEvent event;
    while (reader->Read(&event)) {
      reached = true;
      if (give_up) {
        if (live) out << "\n";
        notices << "erpo: reconnected to the coordinator at " << c.address << "\n";
        give_up.reset();
      }
      if (event.has_job()) {
        *final_job = event.job();
        continue;
      }
      const v1::IterationEvent& e = event.iteration();
      next_iteration = e.iteration() + 1;
      PrintIteration(job_id, e, max_iterations, json_lines, live, out);
    }
    if (live) out << "\n";
    grpc::Status status = reader->Finish();
    if (status.error_code() != grpc::StatusCode::UNAVAILABLE || reconnect <= absl::ZeroDuration() || !reached) {
      return status;
    }
    if (!give_up) {
      give_up = absl::Now() + reconnect;
      notices << "erpo: lost the coordinator at " << c.address << " (" << status.error_message()
              << "); trying again for " << absl::FormatDuration(reconnect) << "\n";
    }
    if (absl::Now() >= *give_up) return status;
    absl::SleepFor(absl::Milliseconds(500));
  }
}

int Usage(std::ostream& err, const std::string& command, const std::string& message) {
  err << "erpo " << command << ": " << message << "\n";
  return kExitUsage;
}

int Fail(std::ostream& err, const std::string& command, const grpc::Status& status, const std::string& address) {
  err << "erpo " << command << ": " << Describe(status, address) << "\n";
  return ExitFor(status);
}

grpc::Status GetJob(Connection& c, const std::string& id, v1::Job* job) {
  grpc::ClientContext context;
  c.Prepare(context);
  v1::GetJobRequest request;
  request.set_job_id(id);
  return c.stub->GetJob(&context, request, job);
}

void PrintJob(const v1::Job& job, bool as_json, std::ostream& out) {
  if (as_json) {
    out << JobJson(job).dump() << "\n";
    return;
  }
  out << absl::StrFormat("%s  %s  %s  iteration %d  env steps %d  optimality %s%s\n", job.job_id(),
                         EnvLabel(job.spec().env()),
                         StateName(job.state()), job.iterations(), job.total_env_steps(),
                         job.iterations() > 0 ? OptimalityText(job.last()) : "-",
                         job.message().empty() ? "" : absl::StrCat("  (", job.message(), ")"));
  if (!job.last().warning().empty()) out << "warning: " << job.last().warning() << "\n";
}

}  // namespace

bool IsServiceCommand(const std::string& command) {
  return command == "submit" || command == "status" || command == "list" || command == "watch" ||
         command == "cancel" || command == "policy";
}

int RunServiceCommand(const std::string& command, const wire::ChannelOptions& coordinator,
                      const std::vector<std::string>& args, std::ostream& out, std::ostream& err,
                      bool stdout_is_terminal) {
  const bool policy_command = command == "policy";
  std::vector<std::string> rest = args;
  if (policy_command) {
    if (rest.empty() || (rest[0] != "get" && rest[0] != "--help")) {
      return Usage(err, command, "usage: erpo policy get JOB_ID [--which train|new|greedy] [--format json|csv|npy] [-o FILE]");
    }
    if (rest[0] == "get") rest.erase(rest.begin());
  }
  for (std::string& a : rest) {
    if (a == "-o") a = "--out";
  }
  std::vector<base::FlagSpec> flags;
  std::string usage;
  std::string summary;
  if (command == "submit") {
    flags = SubmitFlags();
    usage = "erpo submit --env LEVEL|FILE (--base LEVEL|FILE | --base-policy FILE) [--preset NAME] [--seed N] [--set k=v ...] [--wait]\n       erpo submit --job FILE [--wait]";
    summary = "Submits an adaptation job to the coordinator and prints its id; with --wait, follows it\nto the end and prints its state and optimality. Takes erpo run's job flags.";
  } else if (command == "status") {
    flags = {kOutputFlag, kHelpFlag};
    usage = "erpo status JOB_ID";
    summary = "Prints a job's state, iteration, env steps and optimality.";
  } else if (command == "list") {
    flags = {kOutputFlag, kHelpFlag};
    usage = "erpo list";
    summary = "Lists the coordinator's jobs, oldest first.";
  } else if (command == "watch") {
    flags = {kReconnectFlag, kOutputFlag, kHelpFlag};
    usage = "erpo watch JOB_ID [--reconnect SECONDS]";
    summary = "Follows a job: one progress line per iteration (iteration, w, return, optimality,\nsteps/s, ETA) until it ends; then its final state.";
  } else if (command == "cancel") {
    flags = {kOutputFlag, kHelpFlag};
    usage = "erpo cancel JOB_ID";
    summary = "Cancels a job; its committed iterations and policy stay available.";
  } else {
    flags = {{"which", "train|new|greedy", "which policy (default train)"},
             {"format", "json|csv|npy", "file format (default: from -o's extension, else json)"},
             {"out", "FILE", "write to FILE (-o FILE); default standard output"},
             kHelpFlag};
    usage = "erpo policy get JOB_ID [--which train|new|greedy] [--format json|csv|npy] [-o FILE]";
    summary = "Fetches a job's policy of its last committed iteration.";
  }
  auto line = base::CommandLine::Parse(command, rest, flags);
  if (!line.ok()) return Usage(err, command, std::string(line.status().message()));
  if (line->Has("help")) {
    out << base::FormatHelp(usage, summary, flags)
        << "\nThe coordinator is --coordinator HOST:PORT before the command, or $ERPO_COORDINATOR\n"
           "(default 127.0.0.1:7431).\n";
    return kExitOk;
  }
  const std::string output = line->Get("output").value_or("text");
  if (output != "text" && output != "json") return Usage(err, command, "--output must be text or json");
  const bool as_json = output == "json";
  absl::Duration reconnect = absl::Seconds(60);
  if (auto text = line->Get("reconnect")) {
    double seconds = 0;
    if (!absl::SimpleAtod(*text, &seconds) || !(seconds >= 0) || seconds > 86400) {
      return Usage(err, command, absl::StrCat("--reconnect must be a number of seconds in [0, 86400]; got '", *text, "'"));
    }
    reconnect = absl::Seconds(seconds);
  }
  auto connected = Connect(coordinator);
  if (!connected.ok()) {
    err << "erpo " << command << ": " << connected.status().message() << "\n";
    return kExitUsage;
  }
  Connection& c = *connected;
  const std::vector<std::string>& positional = line->positional();
  const bool needs_id = command != "submit" && command != "list";
  if (needs_id && positional.size() != 1) return Usage(err, command, "give exactly one JOB_ID (see erpo list)");
  if (!needs_id && !positional.empty()) return Usage(err, command, absl::StrCat("unexpected argument '", positional[0], "'"));

  if (command == "submit") {
    TableUploads uploads;
    auto spec = SpecFrom(*line, &uploads);
    if (!spec.ok()) {
      err << "erpo submit: " << spec.status().message() << "\n";
      return spec.status().code() == absl::StatusCode::kInvalidArgument ? kExitUsage : kExitFailure;
    }
    for (const auto& [digest, bytes] : uploads) {
      if (grpc::Status st = Upload(c, digest, bytes, err); !st.ok()) return Fail(err, command, st, c.address);
    }
    v1::SubmitJobRequest request;
    *request.mutable_spec() = *std::move(spec);
    if (auto id = line->Get("request-id")) {
      request.set_request_id(*id);
    } else {
      std::random_device random;
      request.set_request_id(absl::StrFormat("cli-%08x%08x%08x%08x", random(), random(), random(), random()));
    }
    // A large job takes the coordinator a while to prepare; a retry with the same request id
    // gets the same job, never a second one.
    v1::SubmitJobResponse response;
    grpc::Status submitted;
    for (int attempt = 0; attempt < 3; ++attempt) {
      grpc::ClientContext context;
      c.Prepare(context, 60);
      submitted = c.stub->SubmitJob(&context, request, &response);
      // Only a coordinator that is there but slow is asked again; one that cannot be reached
      // fails at once, in one line (docs/CLI.md, exit 3).
      if (submitted.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED || attempt == 2) break;
      err << "erpo submit: no answer within 60 s; asking again with request id " << request.request_id() << "\n";
    }
    if (!submitted.ok()) {
      if (submitted.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED) {
        err << "erpo submit: the coordinator may still be preparing the job: submit again with --request-id "
            << request.request_id() << " to get it, not a second one\n";
      }
      return Fail(err, command, submitted, c.address);
    }
    if (!line->Has("wait")) {
      if (as_json) {
        out << json{{"job_id", response.job_id()}}.dump() << "\n";
      } else {
        out << response.job_id() << "\n";
      }
      return kExitOk;
    }
    if (!as_json) out << "submitted " << response.job_id() << "\n";
    v1::Job job;
    if (grpc::Status st = Follow(c, response.job_id(), false, stdout_is_terminal && !as_json,
                                 as_json ? err : out, err, reconnect, &job);
        !st.ok()) {
      return Fail(err, command, st, c.address);
    }
    PrintJob(job, as_json, out);
    return ExitFor(job);
  }
  if (command == "status") {
    v1::Job job;
    if (grpc::Status st = GetJob(c, positional[0], &job); !st.ok()) return Fail(err, command, st, c.address);
    PrintJob(job, as_json, out);
    return kExitOk;
  }
  if (command == "list") {
    json jobs = json::array();
    v1::ListJobsRequest request;
    request.set_page_size(1000);  // a coordinator's whole history may not fit one message
    v1::ListJobsResponse response;
    do {
      grpc::ClientContext context;
      c.Prepare(context);
      request.set_page_token(response.next_page_token());
      response.Clear();
      if (grpc::Status st = c.stub->ListJobs(&context, request, &response); !st.ok()) {
        return Fail(err, command, st, c.address);
      }
      for (const v1::Job& job : response.jobs()) {
        if (as_json) {
          jobs.push_back(JobJson(job));
        } else {
          PrintJob(job, false, out);
        }
      }
    } while (!response.next_page_token().empty());
    if (as_json) out << jobs.dump() << "\n";
    return kExitOk;
  }
  if (command == "watch") {
    v1::Job job;
    if (grpc::Status st = Follow(c, positional[0], as_json, stdout_is_terminal && !as_json, out, err, reconnect, &job);
        !st.ok()) {
      return Fail(err, command, st, c.address);
    }
    PrintJob(job, as_json, out);
    return ExitFor(job);
  }
  if (command == "cancel") {
    grpc::ClientContext context;
    c.Prepare(context);
    v1::CancelJobRequest request;
    request.set_job_id(positional[0]);
    v1::CancelJobResponse response;
    if (grpc::Status st = c.stub->CancelJob(&context, request, &response); !st.ok()) return Fail(err, command, st, c.address);
    PrintJob(response.job(), as_json, out);
    return kExitOk;
  }
  // policy get
  const std::string which = line->Get("which").value_or("train");
  v1::GetPolicyRequest request;
  request.set_job_id(positional[0]);
  if (which == "train") request.set_which(v1::POLICY_WHICH_TRAIN);
  else if (which == "new") request.set_which(v1::POLICY_WHICH_NEW);
  else if (which == "greedy") request.set_which(v1::POLICY_WHICH_GREEDY);
  else return Usage(err, command, "--which must be train, new or greedy");
  const std::optional<std::string> file = line->Get("out");
  std::string format = line->Get("format").value_or("");
  if (format.empty()) {
    format = "json";
    if (file) {
      auto from_name = PolicyFormatOf(*file);
      if (!from_name.ok()) return Usage(err, command, std::string(from_name.status().message()));
      format = *from_name;
    }
  }
  if (format != "json" && format != "csv" && format != "npy") return Usage(err, command, "--format must be json, csv or npy");
  // Where the bytes go: a file written whole or not at all, or stdout once all arrived.
  std::unique_ptr<base::FileWriter> writer;
  if (file) {
    auto opened = base::FileWriter::Open(*file);
    if (!opened.ok()) {
      err << "erpo policy: " << opened.status().message() << "\n";
      return kExitFailure;
    }
    writer = *std::move(opened);
  }
  std::string buffered;
  const auto emit = [&](absl::string_view bytes) {
    if (writer == nullptr) {
      buffered.append(bytes.data(), bytes.size());
      return absl::OkStatus();
    }
    return writer->Append(bytes);
  };
  // .npy is written as the rows arrive (a 10^7-state table is 320 MB); json and csv are text
  // formats of the whole table, built once it is in.
  const bool stream_rows = format == "npy";
  grpc::ClientContext context;
  c.Prepare(context, std::nullopt);  // a large policy takes a while
  auto reader = c.stub->GetPolicy(&context, request);
  v1::PolicyChunk chunk;
  int states = 0, actions = 0, next_row = 0;
  std::optional<envs::PolicyTable> table;
  absl::Status written;
  while (written.ok() && reader->Read(&chunk)) {
    if (next_row == 0) {
      states = chunk.states();
      actions = chunk.actions();
    }
    if (states < 1 || actions < 1 || chunk.first_row() != next_row || chunk.states() != states ||
        chunk.actions() != actions || chunk.probabilities_size() != static_cast<int64_t>(chunk.rows()) * actions ||
        chunk.rows() > states - next_row) {
      err << "erpo policy: the coordinator sent a malformed policy stream\n";
      return kExitFailure;
    }
    if (stream_rows) {
      if (next_row == 0) {
        base::NpyArray shape;
        shape.shape = {states, actions};
        written = emit(base::FormatNpyHeader(shape));
      }
      if (written.ok()) {
        written = emit(absl::string_view(reinterpret_cast<const char*>(chunk.probabilities().data()),
                                         static_cast<size_t>(chunk.probabilities_size()) * sizeof(double)));
      }
    } else {
      if (!table) table.emplace(states, actions);
      std::copy(chunk.probabilities().begin(), chunk.probabilities().end(), table->row(next_row).begin());
    }
    next_row += chunk.rows();
  }
  if (!written.ok()) {
    context.TryCancel();
    err << "erpo policy: " << written.message() << "\n";
    return kExitFailure;
  }
  if (grpc::Status st = reader->Finish(); !st.ok()) return Fail(err, command, st, c.address);
  if (states == 0 || next_row != states) {
    err << "erpo policy: the policy stream ended early\n";
    return kExitFailure;
  }
  if (!stream_rows) {
    auto bytes = EncodePolicy(*table, format);
    if (!bytes.ok()) {
      err << "erpo policy: " << bytes.status().message() << "\n";
      return kExitFailure;
    }
    written = emit(*bytes);
  }
  if (written.ok() && writer != nullptr) written = writer->Commit();
  if (!written.ok()) {
    err << "erpo policy: " << written.message() << "\n";
    return kExitFailure;
  }
  if (writer == nullptr) out << buffered;
  return kExitOk;
}

}  // namespace erpo::client
