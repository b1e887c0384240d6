// Placeholder: filled in by the a2c work.
