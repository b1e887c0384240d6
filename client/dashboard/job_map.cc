#include "client/dashboard/job_map.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/dashboard/api_json.h"
#include "client/render_map.h"
#include "client/render_svg.h"
#include "envs/environment_loader.h"
#include "envs/environment_spec.h"

namespace erpo::client::dashboard {

absl::StatusOr<std::shared_ptr<const envs::Environment>> JobMapRenderer::EnvironmentOf(
    const v1::EnvironmentRef& ref) {
  if (ref.has_upload_digest()) {
    return absl::FailedPreconditionError(absl::StrCat(
        ref.upload_digest(), " is an uploaded table environment: it has no map to draw"));
  }
  const std::string key = ref.has_catalogue_name() ? ref.catalogue_name() : ref.spec_text();
  {
    base::MutexLock lock(mu_);
    for (auto it = built_.begin(); it != built_.end(); ++it) {
      if (it->first == key) {
        built_.splice(built_.begin(), built_, it);
        return built_.front().second;
      }
    }
  }
  // Built outside the lock: a large generated map takes a while.
  std::shared_ptr<const envs::Environment> env;
  if (ref.has_catalogue_name()) {
    auto loaded = envs::LoadEnvironment(ref.catalogue_name());
    if (!loaded.ok()) return loaded.status();
    env = *std::move(loaded);
  } else {
    auto spec = envs::ParseEnvironmentSpec(ref.spec_text());
    if (!spec.ok()) return spec.status();
    auto built = envs::BuildEnvironment(*spec);
    if (!built.ok()) return built.status();
    env = std::make_shared<const envs::Environment>(*std::move(built));
  }
  base::MutexLock lock(mu_);
  built_.emplace_front(key, env);
  if (built_.size() > kEnvironmentsKept) built_.pop_back();
  return env;
}

absl::StatusOr<std::string> JobMapRenderer::Render(const v1::Job& job,
                                                   const envs::PolicyTable& policy,
                                                   int64_t policy_iteration) {
  auto env = EnvironmentOf(job.spec().env());
  if (!env.ok()) return env.status();
  const std::string env_name = EnvLabel(job.spec().env());
  if (!(*env)->HasMap()) {
    return absl::FailedPreconditionError(
        absl::StrCat(env_name, " is a table environment: it has no map to draw"));
  }
  const envs::TabularMdp& mdp = (*env)->mdp;
  if (absl::Status st = policy.Validate(mdp.num_states(), mdp.num_actions()); !st.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("the job's policy does not fit ", env_name, ": ", st.message()));
  }
  const v1::IterationEvent& last = job.last();
  const std::string optimality =
      job.iterations() > 0 && last.has_train_optimality()
          ? absl::StrFormat(
                "optimality %.4f (exact, of iteration %d)", last.train_optimality(),
                last.has_evaluated_iteration() ? last.evaluated_iteration() : last.iteration())
          : std::string("optimality -: not evaluated exactly yet");
  const std::string title =
      absl::StrCat(env_name, ": greedy actions of ", job.job_id(), "'s pi_train after ",
                   policy_iteration, " iterations\n", optimality);
  return RenderGreedyMapSvg(**env, policy.GreedyActions(), RenderOptions(), title);
}

}  // namespace erpo::client::dashboard
