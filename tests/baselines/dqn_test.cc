// Placeholder: filled in by the dqn work.
