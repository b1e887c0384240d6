#include "worker/job_table_cache.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"

namespace erpo::worker {

JobTableCache::JobTableCache() : JobTableCache(Options{}) {}

JobTableCache::JobTableCache(const Options& options) : options_(options) {}

bool JobTableCache::MarkUsed(const std::string& job_id) {
  JobTables& tables = jobs_[job_id];
  tables.last_used = ++clock_;
  return tables.env != nullptr;
}

void JobTableCache::SetEnvironment(const std::string& job_id,
                                   std::shared_ptr<const envs::Environment> env,
                                   std::shared_ptr<const rollout::CompiledMdp> compiled) {
  JobTables& tables = jobs_[job_id];
  tables.env = std::move(env);
  tables.compiled = std::move(compiled);
}

absl::Status JobTableCache::ApplyPolicyRows(const std::string& job_id,
                                            const PolicyRowsChunk& chunk) {
  JobTables& tables = jobs_[job_id];
  if (tables.receiving == nullptr) {
    if (chunk.from_version < 0) {
      tables.receiving = std::make_shared<rollout::PolicyCdf>();
      tables.receiving->Resize(chunk.num_states, chunk.num_actions);
    } else if (auto base = tables.new_cdfs.find(chunk.from_version);
               base != tables.new_cdfs.end()) {
      // use_count 1: only the cache holds it, and a lease takes it only through Find, under the
      // caller's lock. The next version's changes then go into its own table.
      if (base->second.use_count() == 1) {
        tables.receiving = std::move(base->second);
        tables.new_cdfs.erase(base);
      } else {
        tables.receiving = std::make_shared<rollout::PolicyCdf>(*base->second);
      }
    } else {
      // Changes to a version this worker does not have (it forgot the job, say): the result
      // is not that version, so it is not kept; the lease fails and the coordinator resends
      // whole tables. (Kept, it would pass for the version once pi_old came back, and a lease
      // served then sampled a wrong policy.)
      tables.receiving = std::make_shared<rollout::PolicyCdf>();
      tables.receiving->Resize(chunk.num_states, chunk.num_actions);
      tables.receiving_lacks_base = true;
    }
  }

  absl::Status fit;
  rollout::PolicyCdf& cdf = *tables.receiving;
  const int actions = chunk.num_actions;
  if (actions != cdf.num_actions()) {
    fit = absl::InvalidArgumentError(absl::StrCat("policy rows of job ", job_id, ": ", actions,
                                                  " actions, the version has ", cdf.num_actions()));
  } else if (static_cast<int64_t>(chunk.probabilities.size()) !=
             static_cast<int64_t>(chunk.rows.size()) * actions) {
    fit = absl::InvalidArgumentError(
        absl::StrCat("policy rows of job ", job_id, ": ", chunk.probabilities.size(),
                     " probabilities for ", chunk.rows.size(), " rows of ", actions, " actions"));
  } else {
    int64_t outside = 0;
    for (size_t i = 0; i < chunk.rows.size(); ++i) {
      const int s = chunk.rows[i];
      if (s < 0 || s >= cdf.num_states()) {
        ++outside;
        continue;
      }
      cdf.SetRow(s, chunk.probabilities.subspan(i * static_cast<size_t>(actions),
                                                static_cast<size_t>(actions)));
    }
    if (outside > 0) {
      fit = absl::InvalidArgumentError(absl::StrCat("policy rows of job ", job_id, ": ", outside,
                                                    " state ids outside [0, ", cdf.num_states(),
                                                    ")"));
    }
  }

  if (chunk.last) {
    if (tables.receiving_lacks_base) {
      tables.new_cdfs.erase(chunk.version);
    } else if (chunk.old_policy) {
      tables.old_cdf = std::move(tables.receiving);
    } else {
      tables.new_cdfs[chunk.version] = std::move(tables.receiving);
      while (tables.new_cdfs.size() > options_.versions_kept)
        tables.new_cdfs.erase(tables.new_cdfs.begin());
    }
    tables.receiving.reset();
    tables.receiving_lacks_base = false;
  }
  return fit;
}

void JobTableCache::EvictLeastRecentlyUsed(const std::string& keep) {
  while (jobs_.size() > 1) {
    int64_t bytes = 0;
    for (const auto& [id, tables] : jobs_) bytes += TableBytes(tables);
    if (jobs_.size() <= options_.max_jobs && bytes <= options_.max_table_bytes) break;
    auto oldest = std::min_element(jobs_.begin(), jobs_.end(), [](const auto& a, const auto& b) {
      return a.second.last_used < b.second.last_used;
    });
    if (oldest->first == keep) break;  // it alone is over the budget
    jobs_.erase(oldest);
  }
}

std::optional<LeaseTables> JobTableCache::Find(const std::string& job_id,
                                               int64_t policy_version) const {
  auto found = jobs_.find(job_id);
  if (found == jobs_.end()) return std::nullopt;
  const JobTables& tables = found->second;
  LeaseTables lease{tables.compiled, tables.old_cdf, nullptr};
  if (auto it = tables.new_cdfs.find(policy_version); it != tables.new_cdfs.end())
    lease.new_policy = it->second;
  return lease;
}

int64_t JobTableCache::TableBytes(const JobTables& tables) {
  if (tables.env == nullptr) return 0;
  const int64_t pairs = int64_t{tables.env->mdp.num_states()} * tables.env->mdp.num_actions();
  const int64_t policy_tables = (tables.old_cdf ? 1 : 0) +
                                static_cast<int64_t>(tables.new_cdfs.size()) +
                                (tables.receiving ? 1 : 0);
  const int64_t compiled =
      tables.compiled != nullptr ? static_cast<int64_t>(tables.compiled->TableBytes()) : 0;
  return static_cast<int64_t>(tables.env->mdp.TableBytes()) + compiled + pairs * 8 * policy_tables;
}

}  // namespace erpo::worker
