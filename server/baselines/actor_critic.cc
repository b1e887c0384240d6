// Placeholder: filled in by the actor_critic work.
