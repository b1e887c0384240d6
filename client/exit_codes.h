#ifndef ERPO_CLIENT_EXIT_CODES_H_
#define ERPO_CLIENT_EXIT_CODES_H_

namespace erpo::client {

// Process exit codes of the erpo CLI; scripts depend on them (docs/CLI.md).
enum ExitCode : int {
  kExitOk = 0,
  kExitFailure = 1,  // the command ran and failed: bad input file, environment error, ...
  kExitUsage = 2,    // the command line itself is wrong: unknown command or flag, bad value
  kExitUnavailable = 3,  // the coordinator could not be reached
  kExitJobFailed = 4,    // submit --wait or watch: the job ended failed or cancelled
  // run, submit --wait, watch: the job ended but learnt nothing (no signal, or the result is
  // the start policy); the output's warning says why and what to try.
  kExitNothingLearnt = 5,
};

}  // namespace erpo::client

#endif  // ERPO_CLIENT_EXIT_CODES_H_
