// Placeholder: filled in by the ppo work.
