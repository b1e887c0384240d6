#ifndef ERPO_SERVER_LEASE_SCHEDULER_H_
#define ERPO_SERVER_LEASE_SCHEDULER_H_

#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/time/time.h"
#include "rollout/parallel_sampler.h"

namespace erpo::server {

// Which worker samples which shard: the coordinator's lease scheduler, shards x leases x
// workers and nothing else (no policies, no results, no threads).
//
// A job puts an iteration's shards up for lease (BeginIteration). A worker takes leases
// (Take): round-robin over the jobs with pending shards, at most four a slot (the others
// queue at the worker, so it never waits a round trip for work), but more than one a slot
// only while no other worker that could take the shard has a free slot (an iteration's
// shards spread over the idle workers first, so every worker has work and one frozen worker
// holds few of them), none while it is silent (a
// lease of it expired and it has not been heard from since), none of a job it is backing off
// from (it failed a lease of it: 10 ms, doubling to 5 s, until a result of it is accepted).
// Once nothing is pending, an idle worker takes a second copy of a shard that another worker
// has held for three times the iteration's mean shard time, in an iteration more than half
// done: one slow worker does not stall the job, and the first result wins.
//
// Every lease ends exactly once: its result accepted or found stale (Complete), rejected
// (Complete with a result that does not fit), failed by its worker (Fail), past its deadline
// (Expire), or its worker or job gone (RemoveWorker, RemoveJob). A lease that ends without an
// accepted result puts its shard back at the front of the job's queue, unless that iteration
// is over or the shard done.
//
// Clock-injected: every call that needs the time takes `now`. Thread-compatible: the caller
// (JobManager, under its mu_) serialises the calls.
class LeaseScheduler {
 public:
  explicit LeaseScheduler(absl::Duration lease_timeout) : lease_timeout_(lease_timeout) {}

  struct Lease {
    uint64_t id = 0;
    uint64_t worker = 0;
    std::string job_id;
    int64_t iteration = 0;
    int shard = 0;
    int64_t first = 0;  // the shard's episodes [first, first + count)
    int64_t count = 0;
    absl::Time deadline;
  };
  struct Counters {
    int64_t leases_offered = 0;
    int64_t leases_reoffered = 0;   // shards put back after a lease ended without a result
    int64_t leases_duplicated = 0;  // second copies of straggling shards
  };
  // How a lease ended in Complete.
  enum class Outcome {
    kAccepted,  // the shard is done: the caller keeps the result
    kStale,     // no such lease of this worker, its iteration is over, the shard is done, or
                // the result is for another policy version than the lease's
    kRejected,  // the result does not fit the lease
  };

  // Workers. A removed worker's leases end.
  void AddWorker(uint64_t worker, int slots);
  void RemoveWorker(uint64_t worker);
  // The worker said something: a silent one may take leases again.
  void Heard(uint64_t worker);

  // Jobs, leased round-robin in the order added. A removed job's leases end.
  void AddJob(const std::string& job_id);
  void RemoveJob(const std::string& job_id);
  // Puts the iteration's shards up for lease, all pending, in order.
  void BeginIteration(const std::string& job_id, int64_t iteration, const std::vector<rollout::Shard>& shards);
  // No more leases of the iteration; its outstanding leases end as stale when they come back.
  void EndIteration(const std::string& job_id);

  // A lease for the worker if it can take one now.
  std::optional<Lease> Take(uint64_t worker, absl::Time now);
  // The worker's outstanding lease `lease_id` if it is still of a current iteration and its
  // shard not done (what a result would be checked against); null otherwise.
  const Lease* Current(uint64_t worker, uint64_t lease_id) const;
  // The worker's result for the lease, sampled with policy version `version` (a job's version
  // is its iteration), that `fits` its lease or not. Ends the lease, which goes to `*ended` when
  // there was one (an accepted result's job, shard and iteration).
  Outcome Complete(uint64_t worker, uint64_t lease_id, int64_t version, bool fits, absl::Time now,
                   Lease* ended = nullptr);
  // The worker could not serve the lease (it could not build the environment, say): it ends,
  // and the worker backs off from that job. The job's id, or nullopt when there was no such
  // lease of the worker or it was stale (its iteration over or its shard done: a worker writes
  // a new policy version over an old one no lease holds, so a straggler's queued copy can find
  // its version gone; that is no reason to back off or resend its tables).
  std::optional<std::string> Fail(uint64_t worker, uint64_t lease_id, absl::Time now);
  // Ends every lease past its deadline; their workers are silent until heard from.
  void Expire(absl::Time now);

  // Bumped whenever work may have appeared for some worker (a shard pending, a worker heard,
  // added or removed, a back-off or a straggler copy possible): waiters compare it.
  uint64_t work_generation() const { return work_generation_; }
  const Counters& counters() const { return counters_; }
  size_t outstanding_leases() const { return leases_.size(); }
  // Shards of iterations being sampled that wait for a worker (none can take them now).
  int64_t pending_shards() const;

 private:
  struct Shard {
    int64_t first = 0;
    int64_t count = 0;
    bool done = false;     // its result was accepted
    bool pending = false;  // in the job's queue
    int copies = 0;        // leases made of it
    absl::Time offered_at;  // of the first lease
  };
  struct Job {
    bool sampling = false;
    int64_t iteration = 0;
    std::vector<Shard> shards;
    std::deque<int> pending;
    int done_shards = 0;
    absl::Duration done_time;  // summed over the done shards, from first offer to result
  };
  struct Worker {
    int slots = 1;
    int outstanding = 0;
    bool silent = false;
    struct Refusals {
      int failures = 0;
      absl::Time until;
    };
    std::map<std::string, Refusals> refusals;  // per job whose lease it failed
  };

  bool BackingOff(const Worker& worker, const std::string& job_id, absl::Time now) const;
  // Some worker other than `worker_id`, not silent nor backing off from the job, has a slot
  // with no lease.
  bool AnotherHasAFreeSlot(uint64_t worker_id, const std::string& job_id, absl::Time now) const;
  std::optional<Lease> StragglerCopy(uint64_t worker_id, absl::Time now);
  Lease Grant(uint64_t worker_id, Worker& worker, const std::string& job_id, Job& job, int shard,
              absl::Time now);
  // Ends `lease` without a result: its shard goes back to the front of the queue if its
  // iteration still needs it.
  void OfferAgain(const Lease& lease);
  void Release(const Lease& lease);  // the worker's count, once the lease has ended
  void WorkChanged() { ++work_generation_; }

  const absl::Duration lease_timeout_;
  std::map<std::string, Job> jobs_;
  std::vector<std::string> order_;  // jobs in the order added
  size_t next_job_ = 0;             // round-robin position in order_
  std::map<uint64_t, Worker> workers_;
  std::map<uint64_t, Lease> leases_;  // outstanding, by id
  uint64_t next_lease_ = 1;
  uint64_t work_generation_ = 0;
  Counters counters_;
};

// Whether leasing an iteration of `steps` env steps to `workers` workers with `slots` slots in
// all costs less than sampling it on `here_threads` of the coordinator's threads: either way
// the threads or slots share the steps, but the workers are sent the `changed_rows` rows of
// `actions` probabilities the last update changed (each on its own stream, at once), and the
// iteration waits a round trip. The figures are fitted on this project's 2-core machine with
// two workers (docs/SERVICE.md, "Small iterations sampled by the coordinator"): 60 ns an env
// step, 3.5 ns a byte of policy rows (with the statistics back and the copies of both), 2.5 ms
// a round trip (an iteration of eight shards). No worker: false.
bool LeasingCostsLess(int64_t steps, int64_t changed_rows, int actions, int workers, int slots, int here_threads);

}  // namespace erpo::server

#endif  // ERPO_SERVER_LEASE_SCHEDULER_H_
