#include "experiments/baselines/vector_env.h"

#include "absl/strings/str_cat.h"

namespace erpo::baselines {

absl::StatusOr<VectorEnv> VectorEnv::Create(
    std::vector<std::shared_ptr<const envs::TabularMdp>> variants, int n_envs, uint64_t seed) {
  if (variants.empty())
    return absl::InvalidArgumentError("a learner needs at least one environment");
  if (n_envs < 1 || n_envs > 1024) {
    return absl::InvalidArgumentError(
        absl::StrCat("n_envs = ", n_envs, " is out of range; allowed: [1, 1024]"));
  }
  for (const auto& mdp : variants) {
    if (mdp == nullptr || mdp->num_states() == 0)
      return absl::InvalidArgumentError("an environment variant is empty");
    const envs::TabularMdp& first = *variants.front();
    if (mdp->num_states() != first.num_states() || mdp->num_actions() != first.num_actions() ||
        mdp->max_steps() != first.max_steps()) {
      return absl::InvalidArgumentError(absl::StrCat(
          "environment variants differ in shape: ", mdp->num_states(), " states x ",
          mdp->num_actions(), " actions, cap ", mdp->max_steps(), " against ", first.num_states(),
          " x ", first.num_actions(), ", cap ", first.max_steps()));
    }
  }
  VectorEnv env;
  env.variants_ = std::move(variants);
  env.envs_.resize(static_cast<size_t>(n_envs));
  for (int i = 0; i < n_envs; ++i) {
    env.envs_[i].rng =
        envs::CounterRng(envs::StreamKey(seed, 0x76656e76, static_cast<uint64_t>(i)));
    env.Reset(env.envs_[i]);
  }
  return env;
}

void VectorEnv::Reset(Slot& slot) {
  slot.mdp = variants_.size() == 1
                 ? variants_.front().get()
                 : variants_[slot.rng.NextBelow(static_cast<uint64_t>(variants_.size()))].get();
  const auto starts = slot.mdp->start_states();
  const auto probabilities = slot.mdp->start_probabilities();
  slot.state = starts[SampleIndex(
      static_cast<int>(starts.size()), [&](int i) { return probabilities[i]; },
      slot.rng.NextDouble())];
  slot.step = 0;
}

VectorEnv::Transition VectorEnv::Step(int env, int action) {
  Slot& slot = envs_[env];
  const auto outcomes = slot.mdp->outcomes(slot.state, action);
  const envs::Outcome& o = outcomes[SampleIndex(
      static_cast<int>(outcomes.size()), [&](int i) { return outcomes[i].probability; },
      slot.rng.NextDouble())];
  ++slot.step;
  ++env_steps_;
  Transition t;
  t.state = slot.state;
  t.action = action;
  t.reward = slot.mdp->Reward(o, slot.step);
  t.next_state = o.next_state;
  t.terminal = o.terminal;
  t.truncated = !o.terminal && slot.step >= slot.mdp->max_steps();
  if (t.terminal || t.truncated) {
    ++episodes_completed_;
    Reset(slot);
  } else {
    slot.state = o.next_state;
  }
  return t;
}

}  // namespace erpo::baselines
