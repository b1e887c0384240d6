// Placeholder: filled in by the planners work.
